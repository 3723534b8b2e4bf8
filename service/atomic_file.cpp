#include "service/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace moura {

namespace {

namespace fs = std::filesystem;

std::string why(const std::string& path, const char* what) {
  return path + ": " + what + ": " + std::strerror(errno);
}

// fsync of a folder: the names made or renamed in it are durable. -1 when it cannot be opened.
int sync_folder(const fs::path& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return -1;
  const int rc = ::fsync(fd);
  ::close(fd);
  return rc;
}

}  // namespace

bool write_fully(int fd, std::string_view text) {
  while (!text.empty()) {
    const ssize_t n = ::write(fd, text.data(), text.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    text.remove_prefix(static_cast<std::size_t>(n));
  }
  return true;
}

std::optional<std::string> write_file_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".part";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) return why(tmp, "cannot write");
  const auto fail = [&](const char* what) {
    std::string e = why(tmp, what);
    ::close(fd);
    ::unlink(tmp.c_str());
    return e;
  };
  if (!write_fully(fd, text)) return fail("cannot write");
  // The data reach the disk before the name does: a power cut leaves the old file or the new one,
  // never a new name over an empty file.
  if (::fsync(fd) != 0) return fail("fsync");
  if (::close(fd) != 0) {
    std::string e = why(tmp, "cannot write");
    ::unlink(tmp.c_str());
    return e;
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return path + ": " + ec.message();
  // The rename is durable once the folder is synced; the folders above it too, in case the caller
  // has just made them (a report's day folder).
  const fs::path dir = fs::path(path).parent_path();
  if (sync_folder(dir) != 0) return why(dir.empty() ? "." : dir.string(), "fsync");
  std::error_code aec;
  const fs::path abs = fs::absolute(dir, aec);
  if (!aec)
    for (fs::path p = abs.parent_path(); p.has_relative_path(); p = p.parent_path())
      sync_folder(p);
  return std::nullopt;
}

}  // namespace moura
