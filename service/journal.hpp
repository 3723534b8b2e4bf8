// The raw journal: every line received from the instrument, as received, in CSV v1 files of one UTC
// day each (<dir>/<station>-YYYY-MM-DD.csv, with the v1 header), for two reasons: a scientist can
// reprocess the campaign from what the instrument really sent (`moura compare --raw`), and after a
// crash the service replays the lines received since its last checkpoint, so nothing is lost.
// Each line is written out (write(2)) before anything made from it reaches the store (the service
// publishes the frame's CalibratedSample first): kill -9 keeps it, and a replay makes what was stored.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "core/time.hpp"

namespace moura {

class RawJournal {
 public:
  struct Position {
    std::string file;  // the file's name in the journal's folder ("" before the first line)
    std::int64_t offset = 0;
  };

  // nullptr with `error` when the folder cannot be made.
  static std::unique_ptr<RawJournal> open(const std::string& dir, const std::string& station,
                                          std::string& error);
  ~RawJournal();
  RawJournal(const RawJournal&) = delete;
  RawJournal& operator=(const RawJournal&) = delete;

  // Appends a line (without its line end) to the file of `day` (days since the epoch); false, with
  // error(), when it could not be written.
  bool append(std::string_view line, std::int64_t day);
  // After the last line appended (or the end of the newest file at open).
  Position position() const { return position_; }
  // Each line after `from`, in order, through every later file; header lines are passed over.
  // Returns the count, or -1 with `error`.
  std::int64_t replay(const Position& from, const std::function<void(std::string_view)>& line,
                      std::string& error) const;
  // Deletes files of days before `day`; returns how many.
  int prune(std::int64_t day);
  const std::string& error() const { return error_; }
  const std::string& dir() const { return dir_; }
  std::string file_name(std::int64_t day) const;

 private:
  RawJournal() = default;
  bool switch_to(std::int64_t day);
  std::string dir_, prefix_;
  int fd_ = -1;
  std::int64_t day_ = INT64_MIN;
  Position position_;
  std::string error_;
};

}  // namespace moura
