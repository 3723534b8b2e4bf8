#include "service/atomic_file.hpp"

#include <filesystem>
#include <fstream>

namespace moura {

std::optional<std::string> write_file_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".part";
  {
    std::ofstream os(tmp, std::ios::binary | std::ios::trunc);
    os.write(text.data(), static_cast<std::streamsize>(text.size()));
    os.close();
    if (!os) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      return path + ": cannot write";
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return path + ": " + ec.message();
  return std::nullopt;
}

}  // namespace moura
