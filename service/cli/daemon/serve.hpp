// What `moura serve` and `moura demo` share: logging and the signals they wait for.
#pragma once

#include <signal.h>

#include <string>

namespace moura::cli {

// spdlog to stderr: plain lines for the journal under systemd, UTC-stamped by hand.
void setup_logging(const std::string& level);

// SIGTERM, SIGINT and SIGHUP, blocked in every thread and taken by wait() in the one that made this.
// They stay blocked when this goes: a stop signal often comes twice (timeout(1) sends it to the
// process and to its group, systemd to the main process and then the cgroup), and a second one
// still pending when the mask was restored would kill the process on its way out of a clean stop.
class SignalSet {
 public:
  SignalSet();
  ~SignalSet() = default;
  SignalSet(const SignalSet&) = delete;
  SignalSet& operator=(const SignalSet&) = delete;
  // The signal that came within `seconds`, or 0.
  int wait(double seconds);

 private:
  sigset_t set_;
};

}  // namespace moura::cli
