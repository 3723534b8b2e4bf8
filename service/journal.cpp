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

namespace moura {

namespace fs = std::filesystem;

namespace {

bool write_all(int fd, std::string_view s) {
  while (!s.empty()) {
    const ssize_t n = ::write(fd, s.data(), s.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    s.remove_prefix(static_cast<std::size_t>(n));
  }
  return true;
}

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
  // The station's name, kept to characters that are safe in a file name.
  for (char c : station)
    j->prefix_ += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ? c : '_';
  j->prefix_ += '-';
  const std::vector<std::string> files = journal_files(dir, j->prefix_);
  if (!files.empty()) {
    j->position_.file = files.back();
    j->position_.offset = static_cast<std::int64_t>(fs::file_size(fs::path(dir) / files.back(), ec));
    if (ec) j->position_.offset = 0;
  }
  return j;
}

RawJournal::~RawJournal() {
  if (fd_ >= 0) ::close(fd_);
}

std::string RawJournal::file_name(std::int64_t day) const {
  return prefix_ + format_iso8601(day * kNsPerDay).substr(0, 10) + ".csv";
}

bool RawJournal::switch_to(std::int64_t day) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  const std::string name = file_name(day);
  const std::string path = (fs::path(dir_) / name).string();
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    error_ = fmt::format("{}: {}", path, std::strerror(errno));
    return false;
  }
  struct stat st {};
  ::fstat(fd_, &st);
  std::int64_t size = st.st_size;
  if (size == 0) {
    const std::string header = std::string(kRawFrameHeader) + "\n";
    if (!write_all(fd_, header)) {
      error_ = fmt::format("{}: {}", path, std::strerror(errno));
      return false;
    }
    size = static_cast<std::int64_t>(header.size());
  }
  day_ = day;
  position_ = {name, size};
  return true;
}

bool RawJournal::append(std::string_view line, std::int64_t day) {
  // A line from an earlier day than the open file's (a clock step back) stays in the open file: the
  // journal keeps the order the lines came in.
  if ((fd_ < 0 || day > day_) && !switch_to(std::max(day, day_))) return false;
  std::string buf;
  buf.reserve(line.size() + 1);
  buf.append(line);
  buf += '\n';
  if (!write_all(fd_, buf)) {
    error_ = fmt::format("{}: {}", (fs::path(dir_) / position_.file).string(), std::strerror(errno));
    // A partial line would be read back as a bad frame; cut it off so the file stays line-aligned.
    if (::ftruncate(fd_, position_.offset) != 0) {
    }
    return false;
  }
  error_.clear();
  position_.offset += static_cast<std::int64_t>(buf.size());
  return true;
}

std::int64_t RawJournal::replay(const Position& from, const std::function<void(std::string_view)>& on_line,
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
    if (name == from.file) in.seekg(from.offset);
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // a last line without its '\n' was cut short by a crash: not a frame
      if (line.rfind("time_utc,", 0) == 0) continue;
      on_line(line);
      ++n;
    }
  }
  return n;
}

int RawJournal::prune(std::int64_t day) {
  int n = 0;
  const std::string keep = file_name(day);
  for (const std::string& name : journal_files(dir_, prefix_)) {
    if (name >= keep || name == position_.file) continue;
    std::error_code ec;
    if (fs::remove(fs::path(dir_) / name, ec)) ++n;
  }
  return n;
}

}  // namespace moura
