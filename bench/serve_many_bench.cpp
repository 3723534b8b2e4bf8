// Many stations on one host, and a soak (issue 13, "Load and scale"; docs/benchmarks.md).
//
//   build/bench/bench_serve_many [--stations N] [--seconds S] [--monitors M] [--partitions P] [--rate HZ]
//                                [--start-interval S] [--backfill-days D] [--dds-config XML] [--all-to-all]
//                                [--monitor-nice N[,N...]] [--tap-log]
//   build/bench/bench_serve_many --soak [--days D] [--speed X] [--rate HZ] [--sample-s S] [--warmup-days W]
//                                [--joint-fit-days D] [--env NAME=VALUE]...
//
// Many (default 100 stations 0.3 s apart, 600 s, 2 monitors, 2 partitions, 10 Hz): N `moura serve` with
// the simulator at speed 1, one DDS domain of the bench's own, loopback only (the stations' DDS peers are
// the monitors' ports, --all-to-all: every port of the host), station k in partition net-(k mod P),
// M `moura monitor --json --partition '*'` started before them, at nice -10 as on a central host
// (--monitor-nice: one value for all or one per monitor; 0 is the first runs'), and a `moura monitor
// --topic Health` that joins half-way (tests/support/many_stations.hpp). --tap-log writes each line the
// monitors print with its arrival time (serve-many/monitor-N.taplog). Prints each station's discovery time at
// each monitor, the monitors' seq counts, CPU % of a core and VmRSS from /proc, and judges the goals: every
// station heard within 10 s, nothing missing, each service under 2 % of a core and 50 MB, the late
// monitor gets every station's Health. Exit 1 when a goal is missed.
//
// Soak (default 30 simulated days at 100x, 10 Hz: 7.2 h of wall time): one `moura serve` (the simulator,
// the reference server on the same sped-up clock, the bench's Health reader subscribed), its file
// descriptors, threads and VmRSS from /proc every S wall seconds (default 5), the service's own time
// from Health, and the heap (in use, held by the allocator) from the service's systemd STATUS (the bench
// is its NOTIFY_SOCKET; every 10 s); prints the least-squares slope of each per simulated day (after the
// first tenth of the run, or --warmup-days) with its standard error, and writes every sample to
// serve-soak/soak.csv. --joint-fit-days sets [comparison] joint_fit_window_days (14; the estimators'
// steady state comes after it); --env passes a variable to the service (e.g. GLIBC_TUNABLES=...).
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/store.hpp"
#include "support/many_stations.hpp"
#include "support/process.hpp"
#include "support/reference_server.hpp"

namespace fs = std::filesystem;
using namespace moura;
using namespace moura::test;

namespace {

// A domain of the bench's own (the tests use 100 … 158, even): the first free of 200 … 230.
int bench_domain() {
  for (int d = 201; d <= 231; d += 2) {
    const std::string lock =
        (fs::temp_directory_path() / fmt::format("moura-bench-domain-{}.lock", d)).string();
    const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd >= 0 && ::lockf(fd, F_TLOCK, 0) == 0) return d;  // held until exit
    if (fd >= 0) ::close(fd);
  }
  return 231;
}

std::string shipped() {
  return std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
}

int run_many(int argc, char** argv) {
  many::Options o;
  o.stations = 100;
  o.seconds = 600;
  // A central host's set-up (docs/dds.md, "Many participants on one host"): the stations' peers are
  // the monitors, and the services start 0.3 s apart (--all-to-all and --start-interval 0.1 were
  // the first runs' set-up: docs/benchmarks.md).
  o.star = true;
  o.start_interval_s = 0.3;
  // The monitors at nice -10 (a central host's, docs/dds.md): at nice 0 on these 2 cores their DDS
  // threads stood runnable and starved while the services started, and heard stations 10–30 s late.
  o.monitor_nice = {-10};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto next = [&] { return i + 1 < argc ? std::atof(argv[++i]) : 0.0; };
    if (a == "--stations")
      o.stations = static_cast<int>(next());
    else if (a == "--seconds")
      o.seconds = next();
    else if (a == "--monitors")
      o.monitors = static_cast<int>(next());
    else if (a == "--partitions")
      o.partitions = static_cast<int>(next());
    else if (a == "--rate")
      o.rate_hz = next();
    else if (a == "--all-to-all")
      o.star = false;
    else if (a == "--backfill-days")
      o.backfill_days = static_cast<int>(next());
    else if (a == "--start-interval")
      o.start_interval_s = next();
    else if (a == "--dds-config" && i + 1 < argc)
      o.dds_config = argv[++i];
    else if (a == "--monitor-nice" && i + 1 < argc) {
      o.monitor_nice.clear();
      std::string list = argv[++i];
      for (std::size_t at = 0; at <= list.size();) {
        const auto comma = std::min(list.find(',', at), list.size());
        o.monitor_nice.push_back(std::atoi(list.substr(at, comma - at).c_str()));
        at = comma + 1;
      }
    } else if (a == "--tap-log")
      o.tap_log = true;
    else {
      fmt::print(stderr,
                 "usage: bench_serve_many [--stations N] [--seconds S] [--monitors M] [--partitions P] "
                 "[--rate HZ] [--start-interval S] [--backfill-days D] [--dds-config XML] [--all-to-all] "
                 "[--monitor-nice N[,N...]] [--tap-log] | "
                 "--soak [--days D] [--speed X] [--rate HZ] [--sample-s S] [--warmup-days W] "
                 "[--joint-fit-days D] [--env NAME=VALUE]...\n");
      return 2;
    }
  }
  o.domain = bench_domain();
  o.dir = fs::path(MOURA_BINARY_DIR) / "bench" / "serve-many";
  o.moura = std::string(MOURA_BINARY_DIR) + "/moura";
  o.shipped_config = shipped();
  fmt::print(
      "bench_serve_many: {} stations {} s apart, {} s, {} monitors (nice {}), domain {}, stations' peers {}, "
      "load average {}\n",
      o.stations, o.start_interval_s, o.seconds, o.monitors, fmt::join(o.monitor_nice, ","), o.domain,
      o.star ? "the monitors" : "every port of the host", many::loadavg());
  std::fflush(stdout);
  const many::Result r = many::run(o);
  many::print(stdout, o, r, true);
  many::Checks c;
  c.cpu_limit_pct = 2;
  c.rss_limit_mib = 50;
  const auto problems = many::judge(o, r, c);
  for (const auto& p : problems)
    fmt::print("MISSED: {}\n", p);
  fmt::print("bench_serve_many: {}\n",
             problems.empty() ? "every goal met" : fmt::format("{} goal(s) missed", problems.size()));
  return problems.empty() ? 0 : 1;
}

// ------------------------------------------------------------------ soak
// systemd's side of the service's notifications: an abstract datagram socket, read without blocking;
// the heap figures of the last STATUS (service/heap.hpp: "heap X MiB in use, Y MiB held").
class StatusSocket {
 public:
  StatusSocket() {
    name_ = fmt::format("moura-bench-soak-{}", ::getpid());
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::memcpy(a.sun_path + 1, name_.data(), name_.size());
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + name_.size());
    if (fd_ >= 0 && ::bind(fd_, reinterpret_cast<sockaddr*>(&a), len) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~StatusSocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool ok() const { return fd_ >= 0; }
  std::string env() const { return "NOTIFY_SOCKET=@" + name_; }
  // Reads what came; the heap figures (KiB) of the newest STATUS that had them.
  void poll() {
    char buf[4096];
    for (;;) {
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return;
      const std::string m(buf, static_cast<std::size_t>(n));
      const auto at = m.find("heap ");
      double in_use = 0, held = 0;
      if (at != std::string::npos &&
          std::sscanf(m.c_str() + at, "heap %lf MiB in use, %lf MiB held", &in_use, &held) == 2) {
        in_use_kib = static_cast<long>(in_use * 1024);
        held_kib = static_cast<long>(held * 1024);
      }
    }
  }
  long in_use_kib = -1, held_kib = -1;

 private:
  std::string name_;
  int fd_ = -1;
};

int run_soak(int argc, char** argv) {
  double days = 30, speed = 100, rate = 10, every = 5, warmup_days = -1, joint_fit_days = -1;
  std::vector<std::string> env;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    const auto next = [&] { return i + 1 < argc ? std::atof(argv[++i]) : 0.0; };
    if (a == "--days")
      days = next();
    else if (a == "--speed")
      speed = next();
    else if (a == "--rate")
      rate = next();
    else if (a == "--sample-s")
      every = next();
    else if (a == "--warmup-days")
      warmup_days = next();
    else if (a == "--joint-fit-days")
      joint_fit_days = next();
    else if (a == "--env" && i + 1 < argc && std::strchr(argv[i + 1], '=') != nullptr)
      env.emplace_back(argv[++i]);
    else {
      fmt::print(stderr,
                 "usage: bench_serve_many --soak [--days D] [--speed X] [--rate HZ] [--sample-s S] "
                 "[--warmup-days W] [--joint-fit-days D] [--env NAME=VALUE]...\n");
      return 2;
    }
  }
  const int domain = bench_domain();
  const fs::path dir = fs::path(MOURA_BINARY_DIR) / "bench" / "serve-soak";
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir);
  Config c;
  if (const ConfigResult cr = load_config(shipped(), c); !cr) {
    fmt::print(stderr, "{}\n", cr.error->to_string());
    return 1;
  }
  StationConfig& st = c.station;
  st.name = "SOAK";
  st.store.path = (dir / "moura.db").string();
  st.store.raw_dir = (dir / "raw").string();
  st.report.dir = (dir / "reports").string();
  st.dds.domain_id = domain;
  // The writer's history in seconds of data covers 2 s of wall time (docs/reliability.md, Load).
  st.dds.sample_history_s = std::clamp(2 * speed, 30.0, 3600.0);  // the config allows 1 … 3600 s
  st.input.kind = InputKind::simulator;
  st.input.start = parse_iso8601("2013-02-21T00:00:00Z");
  st.input.speed = speed;
  c.simulator.rate_hz = rate;
  st.health_interval_s = 1;
  if (joint_fit_days > 0) c.comparison.joint_fit_window_days = joint_fit_days;
  ReferenceServer ref(c.simulator.field, speed, kStart);
  st.reference.base_url = ref.base_url();
  st.reference.backfill_days = 1;
  st.reference.attempts = 2;
  st.reference.backoff_initial_s = 0.1;
  st.reference.backoff_max_s = 1;
  st.reference.http.total_timeout_s = 5;
  std::ofstream(dir / "station.toml", std::ios::binary | std::ios::trunc) << to_toml(c);

  dds::DdsConfig dc;
  dc.domain_id = domain;
  std::string error;
  auto p = dds::Participant::create(dc, error);
  if (!p) {
    fmt::print(stderr, "{}\n", error);
    return 1;
  }
  dds::Reader health(*p, *dds::find_topic("Health"), error);
  if (!health.ok()) {
    fmt::print(stderr, "{}\n", error);
    return 1;
  }
  fmt::print(
      "bench_serve_many --soak: {} simulated days at {}x, {} Hz ({:.0f} s of wall time), joint fit window {} "
      "days, domain {}, load average {}{}{}\n",
      days, speed, rate, days * 86400 / speed, c.comparison.joint_fit_window_days, domain, many::loadavg(),
      env.empty() ? "" : ", service environment ", fmt::join(env, " "));
  std::fflush(stdout);
  StatusSocket status;
  if (status.ok()) env.push_back(status.env());
  Process serve(
      {std::string(MOURA_BINARY_DIR) + "/moura", "serve", "--config", (dir / "station.toml").string()}, env,
      dir / "serve.out", dir / "serve.err");
  const double t0 = many::wall_now();
  const TimeNs end = kStart + static_cast<TimeNs>(days * 86400) * kNsPerSecond;
  const double limit_s = 1.5 * days * 86400 / speed + 60;
  struct Point {
    double wall_s, sim_days;
    long fds, threads, rss_kib, heap_in_use_kib, heap_held_kib;  // heap: -1 before the first STATUS
  };
  std::vector<Point> pts;
  TimeNs service_time = 0;
  double next = t0 + every, next_print = t0 + 60;
  bool ok = false;
  std::string why;
  while (true) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    void* buf[16] = {};
    dds_sample_info_t info[16];
    const dds_return_t n = dds_take(health.handle(), buf, info, 16, 16);
    for (dds_return_t i = 0; i < n; ++i)
      if (info[i].valid_data)
        service_time = std::max(service_time, static_cast<const moura_Health*>(buf[i])->time_ns);
    if (n > 0) dds_return_loan(health.handle(), buf, n);
    if (status.ok()) status.poll();
    const double now = many::wall_now();
    if (!serve.running()) {
      why = "moura serve ended early:\n" + many::tail_of(dir / "serve.err");
      break;
    }
    if (now >= next && service_time > 0) {
      const many::ProcSample s = many::proc_sample(serve.pid());
      if (s.ok)
        pts.push_back({now - t0, static_cast<double>(service_time - kStart) / 1e9 / 86400, s.fds, s.threads,
                       s.rss_kib, status.in_use_kib, status.held_kib});
      next += every;
    }
    if (now >= next_print && !pts.empty()) {
      const Point& q = pts.back();
      fmt::print(
          "soak: {:.0f} s wall, {:.2f} simulated days, fds {}, threads {}, VmRSS {:.1f} MiB, heap {:.1f} MiB "
          "in use, {:.1f} MiB held\n",
          q.wall_s, q.sim_days, q.fds, q.threads, static_cast<double>(q.rss_kib) / 1024,
          static_cast<double>(q.heap_in_use_kib) / 1024, static_cast<double>(q.heap_held_kib) / 1024);
      std::fflush(stdout);
      next_print += 60;
    }
    if (service_time >= end) {
      ok = true;
      break;
    }
    if (now - t0 > limit_s) {
      why = fmt::format("the service reached {:.2f} of {} simulated days in {:.0f} s",
                        pts.empty() ? 0 : pts.back().sim_days, days, now - t0);
      break;
    }
  }
  const int code = serve.stop(30);
  const double wall = many::wall_now() - t0;
  // Every sample, for reading the curve (soak.csv beside the station's files).
  {
    std::ofstream csv(dir / "soak.csv", std::ios::trunc);
    csv << "wall_s,simulated_days,fds,threads,vmrss_kib,heap_in_use_kib,heap_held_kib\n";
    for (const Point& q : pts)
      csv << fmt::format("{:.1f},{:.4f},{},{},{},{},{}\n", q.wall_s, q.sim_days, q.fds, q.threads, q.rss_kib,
                         q.heap_in_use_kib, q.heap_held_kib);
  }
  // After the warm-up (default: the first tenth of the run; the writer's history and the store's
  // caches fill).
  std::vector<double> x, fds, threads, rss, hx, in_use, held;
  const double from = warmup_days >= 0 ? warmup_days : pts.empty() ? 0 : pts.back().sim_days / 10;
  for (const Point& q : pts)
    if (q.sim_days >= from) {
      x.push_back(q.sim_days);
      fds.push_back(static_cast<double>(q.fds));
      threads.push_back(static_cast<double>(q.threads));
      rss.push_back(static_cast<double>(q.rss_kib) / 1024);
      if (q.heap_in_use_kib >= 0) {
        hx.push_back(q.sim_days);
        in_use.push_back(static_cast<double>(q.heap_in_use_kib) / 1024);
        held.push_back(static_cast<double>(q.heap_held_kib) / 1024);
      }
    }
  fmt::print(
      "soak: {} samples in {:.0f} s wall ({:.2f} simulated days; serve stopped with exit {}), load average "
      "{}\n",
      pts.size(), wall, pts.empty() ? 0 : pts.back().sim_days, code, many::loadavg());
  const auto line = [&](const char* what, const std::vector<double>& y, const char* unit,
                        const std::vector<double>* xs = nullptr) {
    const many::Slope s = many::slope(xs ? *xs : x, y);
    double lo = INFINITY, hi = -INFINITY;
    for (double v : y) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    const bool flat = std::isfinite(s.per_x) && std::abs(s.per_x) <= 3 * s.stderr_per_x + 1e-12;
    fmt::print(
        "soak: {:<8} first {:.1f}, last {:.1f}, range {:.1f} … {:.1f} {}; slope {:+.4f} ± {:.4f} "
        "{}/simulated day "
        "({:+.2f} over 30 days): {}\n",
        what, y.empty() ? NAN : y.front(), y.empty() ? NAN : y.back(), lo, hi, unit, s.per_x, s.stderr_per_x,
        unit, 30 * s.per_x,
        flat ? "flat (within 3 standard errors of zero)" : "NOT within 3 standard errors of zero");
  };
  line("fds", fds, "");
  line("threads", threads, "");
  line("VmRSS", rss, "MiB");
  line("heap use", in_use, "MiB", &hx);
  line("heap held", held, "MiB", &hx);
  // The x axis is the service's clock (Health); the data are the simulator's frames, which fall behind
  // that clock when the fusion thread cannot keep up (a loaded machine, a high speed): the minutes
  // stored say how much of the month really went through.
  bool faithful = false;
  {
    std::string e;
    if (auto store = Store::open((dir / "moura.db").string(), e, true)) {
      const std::vector<MinuteRow> m = store->minutes(st.name, kStart, end + kNsPerDay);
      const double covered =
          m.empty() ? 0 : static_cast<double>(m.back().time + kNsPerMinute - kStart) / 1e9 / 86400;
      faithful = covered >= 0.99 * days;
      fmt::print(
          "soak: data: {} minutes stored, {} … {} ({:.2f} of {} days{})\n", m.size(),
          m.empty() ? "-" : format_iso8601(m.front().time), m.empty() ? "-" : format_iso8601(m.back().time),
          covered, days,
          faithful ? "" : ": the frames fell behind the service's clock, the run is not the whole span");
    } else {
      fmt::print("soak: data: the store could not be read: {}\n", e);
    }
  }
  if (!ok) fmt::print("soak: {}\n", why);
  return ok && faithful && code == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  ::signal(SIGPIPE, SIG_IGN);
  if (argc > 1 && std::string(argv[1]) == "--soak") return run_soak(argc, argv);
  return run_many(argc, argv);
}
