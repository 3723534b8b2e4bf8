// What `moura serve` and `moura demo` share: logging and the signals they wait for.
#pragma once

#include <signal.h>

#include <string>

namespace moura::cli {

// spdlog to stderr: plain lines for the journal under systemd, UTC-stamped by hand.
void setup_logging(const std::string& level);

// SIGTERM, SIGINT and SIGHUP, blocked in every thread and taken by wait() in the one that made this.
class SignalSet {
 public:
  SignalSet();
  ~SignalSet();
  SignalSet(const SignalSet&) = delete;
  SignalSet& operator=(const SignalSet&) = delete;
  // The signal that came within `seconds`, or 0.
  int wait(double seconds);

 private:
  sigset_t set_, old_;
};

}  // namespace moura::cli
