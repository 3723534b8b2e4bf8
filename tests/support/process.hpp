// Child processes of the tests and benchmarks (no gtest here: tests/support is shared with bench/).
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace moura::test {

// A program in the background (args[0] its path), stdout and stderr to files, with extra environment
// (NAME=value, over the inherited one). It dies with this
// process (PR_SET_PDEATHSIG), and is killed when the object goes.
class Process {
 public:
  Process(const std::vector<std::string>& args, const std::vector<std::string>& extra_env,
          const std::filesystem::path& out, const std::filesystem::path& err) {
    std::vector<std::string> a = args;
    std::vector<std::string> env = extra_env;
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      const std::string name = kv.substr(0, kv.find('=') + 1);
      if (std::none_of(extra_env.begin(), extra_env.end(),
                       [&](const std::string& x) { return x.rfind(name, 0) == 0; }))
        env.push_back(kv);
    }
    std::vector<char*> argv, envp;
    for (auto& s : a)
      argv.push_back(s.data());
    argv.push_back(nullptr);
    for (auto& s : env)
      envp.push_back(s.data());
    envp.push_back(nullptr);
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
      ::execve(argv[0], argv.data(), envp.data());
      ::_exit(127);
    }
  }
  ~Process() { stop(0); }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  pid_t pid() const { return pid_; }
  bool running() { return !reap(); }
  // Exit code (128 + signal), or -1 when it is still running after `seconds`.
  int wait(double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!reap() && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return done_ ? code_ : -1;
  }
  // SIGTERM, then SIGKILL when it has not ended within `seconds`.
  int stop(double seconds) {
    if (pid_ <= 0 || reap()) return code_;
    if (seconds > 0) {
      ::kill(pid_, SIGTERM);
      if (wait(seconds) >= 0) return code_;
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    done_ = true;
    code_ = 128 + SIGKILL;
    return code_;
  }

 private:
  bool reap() {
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

// The built `moura`: $MOURA_BINARY when set (ctest sets it), else build/moura.
inline std::string moura_binary() {
  const char* bin = std::getenv("MOURA_BINARY");
  return bin ? bin : (std::string(MOURA_BINARY_DIR) + "/moura");
}

// `moura` with arguments in the background; killed when destroyed.
class Background : public Process {
 public:
  Background(const std::vector<std::string>& args, const std::filesystem::path& out,
             const std::filesystem::path& err)
      : Process(with_binary(args), {}, out, err) {}

 private:
  static std::vector<std::string> with_binary(const std::vector<std::string>& args) {
    std::vector<std::string> all{moura_binary()};
    all.insert(all.end(), args.begin(), args.end());
    return all;
  }
};

}  // namespace moura::test
