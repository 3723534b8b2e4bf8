// What several subcommands share: reading IAGA-2002 inputs with located errors, writing an output,
// and the JSON of a storm event (docs/comparison.md).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fusion/storm_detector.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"

namespace moura::cli {

// Reads every file; each bad one prints its located error (and, with skip_bad, every skipped line).
bool read_iaga_files(const std::vector<std::string>& paths, std::vector<iaga::File>& files,
                     bool skip_bad = false);

// Files of one observatory as one series in X Y Z: read, joined in time order (overlaps noted on
// stderr), not empty, convertible. Prints why not and returns false.
bool read_reference_xyz(const std::vector<std::string>& paths, std::vector<iaga::File>& files,
                        iaga::Joined& joined, iaga::XyzConverter& converter);

// Writes `text` to `path` atomically, or to standard output for "-". Prints why it failed.
int write_output(const std::string& path, const std::string& text);

// A number rounded to `decimals` (readable and byte-stable JSON); NaN → null.
nlohmann::ordered_json rounded(double v, int decimals);

// One storm event as docs/comparison.md's `storms` list has it.
nlohmann::ordered_json storm_json(const StormEvent& e, double latitude_scale);

}  // namespace moura::cli
