// Small helpers shared by the tests: where the data are, temporary folders, running `moura`.
#pragma once

#include <gtest/gtest.h>

#include <fcntl.h>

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

// `moura` with arguments in the background, stdout and stderr to files; killed when destroyed.
class Background {
 public:
  Background(const std::vector<std::string>& args, const std::filesystem::path& out,
             const std::filesystem::path& err) {
    const char* bin = std::getenv("MOURA_BINARY");
    const std::string exe = bin ? bin : (std::string(MOURA_BINARY_DIR) + "/moura");
    std::vector<std::string> all{exe};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all)
      argv.push_back(a.data());
    argv.push_back(nullptr);
    // fork/exec rather than posix_spawn: the child asks to be killed when the test process dies, so
    // a test that crashes leaves no service running behind it.
    const pid_t parent = ::getpid();
    pid_ = ::fork();
    if (pid_ == 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() != parent) ::_exit(127);
      const int o = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int e = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (o < 0 || e < 0) ::_exit(127);
      ::dup2(o, 1);
      ::dup2(e, 2);
      ::execve(exe.c_str(), argv.data(), environ);
      ::_exit(127);
    }
  }
  ~Background() {
    if (pid_ > 0 && !done_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  // Exit code, or -1 when it did not end within the time.
  int wait(double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
      if (poll_exit()) return code_;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  bool running() { return !poll_exit(); }
  pid_t pid() const { return pid_; }

 private:
  bool poll_exit() {
    if (done_ || pid_ <= 0) return true;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      done_ = true;
      code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    return done_;
  }
  pid_t pid_ = -1;
  bool done_ = false;
  int code_ = -1;
};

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
