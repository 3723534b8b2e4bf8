// Whole files in and out (no gtest here: tests/support is shared with bench/).
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace moura::test {

inline std::string read_all(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void write_all(const std::filesystem::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
}

}  // namespace moura::test
