// Small helpers shared by the tests: where the data are, temporary folders, running `moura`. What
// the benchmarks share with them is in tests/support/ (no gtest there).
#pragma once

#include <gtest/gtest.h>

#include <fcntl.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "support/files.hpp"
#include "support/process.hpp"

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
  // MOURA_KEEP_TEST_FILES=1 keeps the folder for a look after the test.
  ~TempDir() {
    if (std::getenv("MOURA_KEEP_TEST_FILES")) return;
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
  const std::string exe = moura_binary();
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

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <sys/file.h>
#include <sys/prctl.h>

#include <chrono>
#include <thread>
#include <vector>

extern char** environ;

namespace moura::test {

// A DDS domain id of the test process's own, so that tests running side by side never hear each
// other: an even id in [100, 160), held with a lock file in the temporary folder for the process's
// life (the next odd id goes with it: a test may move a service there). Ids derived from it: the
// security tests' + 60, in [160, 220); the deploy scripts use 225 and 226. Two processes that merely
// shared getpid() % 100 (the old rule) collided: a service heard another test's station.
inline int test_domain_id() {
  static const int id = [] {
    const int first = static_cast<int>(::getpid() % 30);
    for (int k = 0; k < 30; ++k) {
      const int d = 100 + 2 * ((first + k) % 30);
      const std::string lock =
          (std::filesystem::temp_directory_path() / ("moura-test-domain-" + std::to_string(d) + ".lock"))
              .string();
      const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
      if (fd < 0) continue;
      if (::flock(fd, LOCK_EX | LOCK_NB) == 0) return d;  // the descriptor stays open: held until exit
      ::close(fd);
    }
    return 100 + 2 * first;  // all 30 taken: share one, as before
  }();
  return id;
}

}  // namespace moura::test
