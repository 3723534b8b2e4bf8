// The simulator's raw frames at 1 Hz over [first, end), its transmission errors included, appended to a
// raw journal line by line as `moura serve` journals them (each in its frame's day file): the input of
// the reprocessing test and benchmark. Returns the frames simulated.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "core/time.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/journal.hpp"

namespace moura::test {

inline std::uint64_t journal_simulated_frames(RawJournal& journal, Simulator& sim,
                                              const SyntheticFieldConfig& field, TimeNs first, TimeNs end) {
  std::string lines;
  std::uint64_t frames = 0;
  for (TimeNs t = first; t < end; t += kNsPerSecond, ++frames) {
    lines.clear();
    sim.append_lines(lines, sim.next(t, synthetic_field(field, t)));
    std::string_view v = lines;
    while (!v.empty()) {
      const std::size_t nl = v.find('\n');
      journal.append(v.substr(0, nl), floor_div(t, kNsPerDay));
      v.remove_prefix(nl == std::string_view::npos ? v.size() : nl + 1);
    }
  }
  return frames;
}

}  // namespace moura::test
