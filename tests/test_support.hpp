// Small helpers shared by the tests: where the data are, temporary folders, running `moura`.
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace moura::test {

inline std::filesystem::path shared_dir() {
  return MOURA_SHARED_DIR;
}
inline std::filesystem::path iaga_data(const std::string& name) {
  return shared_dir() / "data" / "iaga2002" / name;
}
inline std::filesystem::path fixture(const std::string& name) {
  return std::filesystem::path(MOURA_TEST_DATA) / name;
}
inline bool have_shared() {
  return std::filesystem::exists(shared_dir() / "data" / "iaga2002");
}

// Skips the test, saying so, when ../shared is absent (CI has it).
#define MOURA_REQUIRE_SHARED()                                                                \
  do {                                                                                        \
    if (!::moura::test::have_shared())                                                        \
      GTEST_SKIP() << "skipped: " << ::moura::test::shared_dir() << " is absent (CI has it)"; \
  } while (0)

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

// A fresh folder under the build tree, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::path(MOURA_BINARY_DIR) / "test-tmp" /
            (std::string(info ? info->test_suite_name() : "t") + "." + (info ? info->name() : "x"));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// Runs the built `moura` with arguments (a shell command line; tests pass only their own paths).
inline RunResult run_moura(const std::string& args, const TempDir& dir) {
  const char* bin = std::getenv("MOURA_BINARY");
  const std::string exe = bin ? bin : (std::string(MOURA_BINARY_DIR) + "/moura");
  const auto out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd = "'" + exe + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = read_all(out);
  r.err = read_all(err);
  return r;
}

}  // namespace moura::test
