#include "service/journal.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <vector>

#include <fmt/format.h>

#include "fusion/raw_frame.hpp"
#include "service/atomic_file.hpp"

namespace moura {

namespace fs = std::filesystem;

namespace {

// Files of this journal, oldest first (the names sort by date).
std::vector<std::string> journal_files(const std::string& dir, const std::string& prefix) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() == prefix.size() + 14 && name.rfind(prefix, 0) == 0 && name.ends_with(".csv"))
      out.push_back(name);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The station's name, kept to characters that are safe in a file name, and '-'.
std::string file_prefix(const std::string& station) {
  std::string p;
  for (char c : station)
    p += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ? c : '_';
  return p + '-';
}

// fsync of a folder: the names made or renamed in it are durable.
bool sync_folder(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  return ok;
}

}  // namespace

std::unique_ptr<RawJournal> RawJournal::open(const std::string& dir, const std::string& station,
                                             std::string& error) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    error = fmt::format("{}: cannot make the raw journal's folder: {}", dir, ec.message());
    return nullptr;
  }
  std::unique_ptr<RawJournal> j(new RawJournal);
  j->dir_ = dir;
  j->prefix_ = file_prefix(station);
  const std::vector<std::string> files = journal_files(dir, j->prefix_);
  if (!files.empty()) {
    j->position_.file = files.back();
    if (!j->repair_newest(error)) return nullptr;
  }
  return j;
}

std::unique_ptr<RawJournal> RawJournal::reader(const std::string& dir, const std::string& station,
                                               std::string& error) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    error = fmt::format("{}: not a folder (the raw journal)", dir);
    return nullptr;
  }
  std::unique_ptr<RawJournal> j(new RawJournal);
  j->dir_ = dir;
  j->prefix_ = file_prefix(station);
  return j;
}

std::vector<std::string> RawJournal::files() const {
  return journal_files(dir_, prefix_);
}

// A power cut can leave the newest file with the start of a line and no line end (what was written
// reached the disk in part): that part is cut off, or the next line appended would merge with it.
// Then the file and the folder are synced: what a crash left in the page cache is durable before a
// replay stores rows made from it.
bool RawJournal::repair_newest(std::string& error) {
  const std::string path = (fs::path(dir_) / position_.file).string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    error = fmt::format("{}: {}", path, std::strerror(errno));
    return false;
  }
  struct stat st {};
  std::int64_t size = ::fstat(fd, &st) == 0 ? st.st_size : 0;
  // The last line end, read backwards a block at a time.
  std::int64_t keep = 0;
  char buf[4096];
  for (std::int64_t end = size; end > 0 && keep == 0;) {
    const std::int64_t from = std::max<std::int64_t>(0, end - static_cast<std::int64_t>(sizeof buf));
    const ssize_t n = ::pread(fd, buf, static_cast<std::size_t>(end - from), from);
    if (n <= 0) break;
    for (ssize_t i = n; i > 0; --i)
      if (buf[i - 1] == '\n') {
        keep = from + i;
        break;
      }
    end = from;
  }
  bool ok = true;
  if (keep < size) {
    ok = ::ftruncate(fd, keep) == 0;
    if (ok)
      repaired_ = fmt::format("{}: a last line cut short ({} byte(s) without a line end) was cut off", path,
                              size - keep);
    size = keep;
  }
  ok = ok && ::fdatasync(fd) == 0;
  if (!ok) error = fmt::format("{}: cannot repair the raw journal: {}", path, std::strerror(errno));
  ::close(fd);
  if (ok && !sync_folder(dir_)) {
    error = fmt::format("{}: cannot sync the raw journal's folder: {}", dir_, std::strerror(errno));
    ok = false;
  }
  position_.offset = size;
  return ok;
}

std::int64_t RawJournal::file_size(const std::string& name) const {
  struct stat st {};
  if (::stat((fs::path(dir_) / name).c_str(), &st) != 0) return -1;
  return st.st_size;
}

bool RawJournal::sync(std::string& error) {
  std::lock_guard l(sync_mu_);
  const std::uint64_t n = appended_.load();
  if (n == synced_ && !folder_dirty_) return true;
  if (fd_ >= 0 && ::fdatasync(fd_) != 0) {
    error =
        fmt::format("{}: fdatasync: {}", (fs::path(dir_) / position_.file).string(), std::strerror(errno));
    return false;
  }
  if (folder_dirty_) {
    if (!sync_folder(dir_)) {
      error = fmt::format("{}: fsync: {}", dir_, std::strerror(errno));
      return false;
    }
    folder_dirty_ = false;
  }
  synced_ = n;
  return true;
}

RawJournal::~RawJournal() {
  if (fd_ >= 0) ::close(fd_);
}

std::string RawJournal::file_name(std::int64_t day) const {
  return prefix_ + format_iso8601(day * kNsPerDay).substr(0, 10) + ".csv";
}

bool RawJournal::switch_to(std::int64_t day) {
  std::lock_guard l(sync_mu_);
  if (fd_ >= 0) {
    // The day's file is left durable: sync() knows only the open one.
    ::fdatasync(fd_);
    ::close(fd_);
  }
  fd_ = -1;
  const std::string name = file_name(day);
  const std::string path = (fs::path(dir_) / name).string();
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    error_ = fmt::format("{}: {}", path, std::strerror(errno));
    return false;
  }
  folder_dirty_ = true;  // the file may be new
  struct stat st {};
  ::fstat(fd_, &st);
  std::int64_t size = st.st_size;
  if (size == 0) {
    const std::string header = std::string(kRawFrameHeader) + "\n";
    if (!write_fully(fd_, header)) {
      error_ = fmt::format("{}: {}", path, std::strerror(errno));
      return false;
    }
    size = static_cast<std::int64_t>(header.size());
  }
  day_ = day;
  position_ = {name, size};
  return true;
}

bool RawJournal::write_line(std::string_view line, std::int64_t day) {
  // A line from an earlier day than the open file's (a clock step back) stays in the open file: the
  // journal keeps the order the lines came in.
  if ((fd_ < 0 || day > day_) && !switch_to(std::max(day, day_))) return false;
  std::string buf;
  buf.reserve(line.size() + 1);
  buf.append(line);
  buf += '\n';
  if (!write_fully(fd_, buf)) {
    error_ = fmt::format("{}: {}", (fs::path(dir_) / position_.file).string(), std::strerror(errno));
    // A partial line would be read back as a bad frame; cut it off so the file stays line-aligned.
    if (::ftruncate(fd_, position_.offset) != 0) {
    }
    return false;
  }
  position_.offset += static_cast<std::int64_t>(buf.size());
  appended_.fetch_add(1);
  return true;
}

bool RawJournal::append(std::string_view line, std::int64_t day) {
  // What a full disk held back goes first, in order.
  while (!held_.empty()) {
    if (!write_line(held_.front().first, held_.front().second)) break;
    held_bytes_ -= held_.front().first.size();
    held_.pop_front();
  }
  if (held_.empty() && write_line(line, day)) {
    error_.clear();
    return true;
  }
  if (held_bytes_ + line.size() <= kMaxHeldBytes) {
    held_.emplace_back(std::string(line), day);
    held_bytes_ += line.size();
  } else {
    ++lost_;
  }
  return false;
}

std::int64_t RawJournal::replay(const Position& from, const std::function<void(std::string_view)>& on_line,
                                std::string& error) const {
  return replay(
      from,
      [&](std::string_view line, const Position&) {
        on_line(line);
        return true;
      },
      error);
}

std::int64_t RawJournal::replay(const Position& from,
                                const std::function<bool(std::string_view, const Position&)>& on_line,
                                std::string& error) const {
  std::int64_t n = 0;
  for (const std::string& name : journal_files(dir_, prefix_)) {
    if (!from.file.empty() && name < from.file) continue;
    const fs::path path = fs::path(dir_) / name;
    std::ifstream in(path, std::ios::binary);
    if (!in) {
      error = fmt::format("{}: cannot read the raw journal", path.string());
      return -1;
    }
    Position at{name, 0};
    if (name == from.file) {
      in.seekg(from.offset);
      at.offset = from.offset;
    }
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // a last line without its '\n' was cut short by a crash: not a frame
      const Position here = at;
      at.offset += static_cast<std::int64_t>(line.size()) + 1;
      if (line.rfind("time_utc,", 0) == 0) continue;
      if (!on_line(line, here)) return n;
      ++n;
    }
  }
  return n;
}

int RawJournal::prune(std::int64_t day, const std::string& needed, bool keep_all) {
  int n = 0;
  if (keep_all) return 0;
  const std::string keep = file_name(day);
  for (const std::string& name : journal_files(dir_, prefix_)) {  // oldest first
    if (name >= keep || name == position_.file || (!needed.empty() && name >= needed)) break;
    std::error_code ec;
    if (fs::remove(fs::path(dir_) / name, ec)) ++n;
  }
  if (n > 0) sync_folder(dir_);
  return n;
}

}  // namespace moura
