// The raw journal: every line received from the instrument, as received, in CSV v1 files of one UTC
// day each (<dir>/<station>-YYYY-MM-DD.csv, with the v1 header), for two reasons: a scientist can
// reprocess the campaign from what the instrument really sent (`moura compare --raw`), and after a
// crash the service replays the lines received since its last checkpoint, so nothing is lost.
// Each line is written out (write(2)) before anything made from it reaches the store (the service
// publishes the frame's CalibratedSample first): kill -9 keeps it, and a replay makes what was stored.
// A power cut keeps only what was synced: sync() makes every line appended so far durable (the file's
// data, and the folder when a day's file was made since), and the service runs it in the store's
// writer before each commit, so the store never holds a row, nor a checkpoint, that the journal cannot
// give again. At open, a last line cut short by a power cut is cut off (the next line would otherwise
// merge with it) and what the files hold is synced.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "core/time.hpp"

namespace moura {

class RawJournal {
 public:
  struct Position {
    std::string file;  // the file's name in the journal's folder ("" before the first line)
    std::int64_t offset = 0;
  };

  // nullptr with `error` when the folder cannot be made or the newest file cannot be repaired.
  static std::unique_ptr<RawJournal> open(const std::string& dir, const std::string& station,
                                          std::string& error);
  // A journal to replay only (`moura reprocess`): nothing in the folder is made, repaired or deleted.
  // nullptr with `error` when the folder is not there.
  static std::unique_ptr<RawJournal> reader(const std::string& dir, const std::string& station,
                                            std::string& error);
  ~RawJournal();
  RawJournal(const RawJournal&) = delete;
  RawJournal& operator=(const RawJournal&) = delete;

  // Appends a line (without its line end) to the file of `day` (days since the epoch); false, with
  // error(), when it could not be written (a full disk): the line is then held in memory, in order,
  // and written before the next one once the disk takes it again (up to kMaxHeldBytes; beyond, lines
  // are dropped and counted in lost()).
  bool append(std::string_view line, std::int64_t day);
  // Lines held in memory, not yet in a file: position() is before them, so no checkpoint may be
  // taken meanwhile (its replay would give them twice).
  std::size_t held() const { return held_.size(); }
  // Lines that could not be written nor held.
  std::uint64_t lost() const { return lost_; }
  static constexpr std::size_t kMaxHeldBytes = 64u << 20;
  // After the last line appended (or the end of the newest file at open).
  Position position() const { return position_; }
  // Each line after `from`, in order, through every later file; header lines are passed over.
  // Returns the count, or -1 with `error`.
  std::int64_t replay(const Position& from, const std::function<void(std::string_view)>& line,
                      std::string& error) const;
  // The same, with each line's own position (where it starts: a checkpoint taken before processing it
  // resumes there); `line` returns false to stop before that line, which is then not counted.
  std::int64_t replay(const Position& from,
                      const std::function<bool(std::string_view, const Position&)>& line,
                      std::string& error) const;
  // Makes every line appended so far durable (fdatasync; the folder too after a new day's file).
  // Safe from another thread than append()'s; cheap when nothing was appended since. False, with
  // `error`, when the system refused.
  bool sync(std::string& error);
  // What open() repaired in the newest file ("" when nothing): for the log.
  const std::string& repaired() const { return repaired_; }
  // The size of a file of the journal (-1 when absent): a checkpoint of an older build may point past it.
  std::int64_t file_size(const std::string& name) const;
  // Deletes files of days before `day`, oldest first, but never the open file nor `needed` or any
  // after it (the file where the stored checkpoint's replay starts; `keep_all`: a checkpoint is stored
  // whose replay starts at the journal's first file). Returns how many.
  int prune(std::int64_t day, const std::string& needed = {}, bool keep_all = false);
  const std::string& error() const { return error_; }
  const std::string& dir() const { return dir_; }
  // The journal's day files, oldest first.
  std::vector<std::string> files() const;
  std::string file_name(std::int64_t day) const;

 private:
  RawJournal() = default;
  bool switch_to(std::int64_t day);
  bool write_line(std::string_view line, std::int64_t day);
  bool repair_newest(std::string& error);
  std::string dir_, prefix_;
  int fd_ = -1;  // changed by the appending thread under sync_mu_, read by sync() under it
  std::int64_t day_ = INT64_MIN;
  Position position_;
  std::string error_, repaired_;
  std::mutex sync_mu_;
  std::atomic<std::uint64_t> appended_{0};                 // lines written so far
  std::uint64_t synced_ = 0;                               // lines durable (under sync_mu_)
  bool folder_dirty_ = false;                              // a file was made since the folder was last synced
  std::deque<std::pair<std::string, std::int64_t>> held_;  // lines not yet written, with their day
  std::size_t held_bytes_ = 0;
  std::uint64_t lost_ = 0;
};

}  // namespace moura
