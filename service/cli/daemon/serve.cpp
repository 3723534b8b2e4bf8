// `moura serve --config FILE`: the unattended service (service/service.hpp). This file is its
// process: logs (spdlog to stderr, for the journal), signals (SIGTERM/SIGINT stop cleanly, SIGHUP
// reloads what can be reloaded and keeps the old config when the new one is bad), and systemd's
// Type=notify with the watchdog (the keep-alive is sent only while the fusion thread goes round).
#include <signal.h>
#include <time.h>

#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include "service/cli/command.hpp"
#include "service/cli/daemon/serve.hpp"
#include "service/config.hpp"
#include "service/heap.hpp"
#include "service/service.hpp"
#include "service/systemd.hpp"

namespace moura::cli {

namespace {

// `<N>`, the syslog priority journald reads at the start of a line on stderr (sd-daemon(3)), so that
// `journalctl -p err` finds the service's errors.
class SyslogPriority : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    int p = 6;
    switch (msg.level) {
      case spdlog::level::trace:
      case spdlog::level::debug:
        p = 7;
        break;
      case spdlog::level::info:
        p = 6;
        break;
      case spdlog::level::warn:
        p = 4;
        break;
      case spdlog::level::err:
        p = 3;
        break;
      case spdlog::level::critical:
        p = 2;
        break;
      default:
        break;
    }
    const char text[3] = {'<', static_cast<char>('0' + p), '>'};
    dest.append(text, text + 3);
  }
  std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<SyslogPriority>(); }
};

}  // namespace

void setup_logging(const std::string& level) {
  auto logger = spdlog::stderr_logger_mt("moura");
  // Under systemd the journal stamps each line and takes its priority from the prefix; by hand, a
  // UTC time helps.
  if (std::getenv("JOURNAL_STREAM")) {
    auto f = std::make_unique<spdlog::pattern_formatter>();
    f->add_flag<SyslogPriority>('*').set_pattern("%*%l: %v");
    logger->set_formatter(std::move(f));
  } else {
    logger->set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %l %v", spdlog::pattern_time_type::utc);
  }
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
  spdlog::flush_on(spdlog::level::info);
}

SignalSet::SignalSet() {
  sigemptyset(&set_);
  sigaddset(&set_, SIGTERM);
  sigaddset(&set_, SIGINT);
  sigaddset(&set_, SIGHUP);
  // Blocked in this thread before any other starts, so every thread inherits the mask and the
  // signals are taken here, synchronously, with sigtimedwait.
  pthread_sigmask(SIG_BLOCK, &set_, nullptr);
}

int SignalSet::wait(double seconds) {
  timespec ts{static_cast<time_t>(seconds),
              static_cast<long>((seconds - static_cast<double>(static_cast<time_t>(seconds))) * 1e9)};
  const int sig = sigtimedwait(&set_, nullptr, &ts);
  return sig > 0 ? sig : 0;
}

namespace {

constexpr std::size_t kLargeBlockBytes = 256 * 1024;

struct ServeOptions {
  std::string config;
  std::string log_level = "info";
};

int run_serve(const ServeOptions& o) {
  SignalSet signals;
  setup_logging(o.log_level);
  // Large blocks (the checkpoints' states, the joint fit's matrices) go back to the system when freed
  // (service/heap.hpp): VmRSS follows the heap in use, not the most it ever was.
  heap_return_large_blocks(kLargeBlockBytes);
  Config config;
  if (const ConfigResult c = load_config(o.config, config); !c) {
    fmt::print(stderr, "{}\n", c.error->to_string());
    return kBadInput;
  }
  ServiceOptions so;
  so.config = config;
  std::string error;
  std::unique_ptr<Service> service = Service::create(so, error);
  if (!service) {
    spdlog::error("{}", error);
    return kFailure;
  }
  service->start();
  const auto watchdog = systemd::watchdog_interval();
  const std::string watchdog_text =
      watchdog ? fmt::format(", watchdog {} s", static_cast<double>(watchdog->count()) * 1e-6) : "";
  // READY=1 once the journal's replay is over; meanwhile STATUS says so, and the keep-alives go on
  // (the fusion thread beats through the replay).
  bool ready = false;
  systemd::notify_status("replaying the raw journal");
  // Keep-alives at a quarter of the watchdog interval, only while the fusion thread is alive.
  const double tick = watchdog ? std::min(1.0, static_cast<double>(watchdog->count()) * 1e-6 / 4) : 1.0;
  auto last_status = std::chrono::steady_clock::now();
  auto last_extend = std::chrono::steady_clock::time_point{};
  int exit_code = kOk;
  for (;;) {
    if (!ready && service->ready()) {
      ready = true;
      systemd::notify_ready("running");
      spdlog::info("moura serve: running ({}{})", o.config, watchdog_text);
    }
    const int sig = signals.wait(ready ? tick : std::min(tick, 0.05));
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      break;
    }
    if (sig == SIGHUP) {
      systemd::notify_reloading();
      Config next;
      if (const ConfigResult c = load_config(o.config, next); !c) {
        spdlog::error("SIGHUP: {}; the running configuration is kept", c.error->to_string());
      } else {
        const auto changes = service->reload(next);
        if (changes.empty()) spdlog::info("SIGHUP: {} reloaded, nothing changed", o.config);
        for (const std::string& line : changes)
          spdlog::info("SIGHUP: {}", line);
      }
      if (ready) systemd::notify_ready("running");
    }
    if (service->finished()) {
      spdlog::info("the input ended: stopping");
      break;
    }
    // While the replay goes on (and the fusion thread with it), the start's timeout is pushed back.
    if (!ready && service->alive(std::chrono::seconds(15)) &&
        std::chrono::steady_clock::now() - last_extend > std::chrono::seconds(1)) {
      last_extend = std::chrono::steady_clock::now();
      systemd::notify_extend_timeout(std::chrono::seconds(30));
    }
    if (watchdog) {
      if (service->alive(std::chrono::duration_cast<std::chrono::milliseconds>(*watchdog / 2)))
        systemd::notify_watchdog();
      else
        spdlog::error("the fusion thread has not gone round for {} s: no keep-alive for the watchdog",
                      static_cast<double>(watchdog->count()) * 0.5e-6);
    }
    if (std::chrono::steady_clock::now() - last_status > std::chrono::seconds(10)) {
      last_status = std::chrono::steady_clock::now();
      systemd::notify_status(service->status_line());
    }
  }
  systemd::notify_stopping();
  service->stop();
  const ServiceCounters c = service->counters();
  spdlog::info("stopped: {} line(s), {} frame(s), {} minute(s), {} estimate(s), {} checkpoint(s)", c.lines,
               c.frames, c.minutes, c.estimates, c.checkpoints);
  return exit_code;
}

}  // namespace

void add_serve_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<ServeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "serve",
      "the unattended service: instrument input, calibration, DDS topics, the reference observatory, "
      "the SQLite store, checkpoints; SIGTERM/SIGINT stop, SIGHUP reloads");
  cmd->add_option("--config", o->config, "the station's configuration (TOML; docs/config.md)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--log-level", o->log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  cmd->callback([o, &exit_code] { exit_code = run_serve(*o); });
}

}  // namespace moura::cli
