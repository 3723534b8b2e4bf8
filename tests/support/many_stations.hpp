// Many stations on one host (issue 13, "Load and scale"; docs/reliability.md): N `moura serve`
// (simulated input, one domain, the stations spread over partitions) and `moura monitor --partition '*'`
// processes started before them, a monitor of Health only that joins late, and /proc sampled for each
// process. Run by bench/serve_many_bench.cpp (a hundred stations) and by the load test
// Load.TenStationsAndAMonitor (ten). No gtest here: the caller judges the figures.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "core/time.hpp"
#include "service/config.hpp"
#include "support/process.hpp"
#include "support/reference_server.hpp"

namespace moura::test::many {

inline double wall_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// ------------------------------------------------------------------ /proc
struct ProcSample {
  bool ok = false;
  double cpu_s = 0;  // utime + stime
  long rss_kib = 0, threads = 0, fds = 0;
};

inline ProcSample proc_sample(pid_t pid) {
  ProcSample s;
  {
    std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
    std::string line;
    if (!std::getline(f, line)) return s;
    const auto close = line.rfind(')');  // the command name may hold spaces
    if (close == std::string::npos) return s;
    std::istringstream in(line.substr(close + 2));
    std::string field;
    unsigned long long utime = 0, stime = 0;
    for (int k = 3; k <= 15 && in >> field; ++k) {
      if (k == 14) utime = std::stoull(field);
      if (k == 15) stime = std::stoull(field);
    }
    s.cpu_s = static_cast<double>(utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
  }
  {
    std::ifstream f("/proc/" + std::to_string(pid) + "/status");
    std::string line;
    while (std::getline(f, line)) {
      if (line.rfind("VmRSS:", 0) == 0) s.rss_kib = std::atol(line.c_str() + 6);
      if (line.rfind("Threads:", 0) == 0) s.threads = std::atol(line.c_str() + 8);
    }
  }
  std::error_code ec;
  for (auto it = std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec))
    ++s.fds;
  s.ok = !ec;
  return s;
}

inline std::string loadavg() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

// Least-squares slope of y over x, and its standard error (NaN with fewer than three points).
struct Slope {
  double per_x = NAN, stderr_per_x = NAN;
};
inline Slope slope(const std::vector<double>& x, const std::vector<double>& y) {
  Slope s;
  const std::size_t n = std::min(x.size(), y.size());
  if (n < 3) return s;
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mx += x[i];
    my += y[i];
  }
  mx /= static_cast<double>(n);
  my /= static_cast<double>(n);
  double sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sxx += (x[i] - mx) * (x[i] - mx);
    sxy += (x[i] - mx) * (y[i] - my);
  }
  if (sxx <= 0) return s;
  s.per_x = sxy / sxx;
  double sse = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = y[i] - my - s.per_x * (x[i] - mx);
    sse += r * r;
  }
  s.stderr_per_x = std::sqrt(sse / static_cast<double>(n - 2) / sxx);
  return s;
}

// ------------------------------------------------------------------ a monitor's output
// What one `moura monitor --json` printed, per station: read from its stdout (a FIFO) on a thread,
// each line looked at for its topic, station and seq without parsing the whole object.
struct Heard {
  double first_sample_wall = 0;  // system clock, s
  double first_health_wall = 0;
  long samples = 0, health = 0;
};

class MonitorTap {
 public:
  // `log`: when given, every line's arrival (wall clock, topic, station) is written there.
  explicit MonitorTap(const std::filesystem::path& fifo, const std::filesystem::path& log = {})
      : path_(fifo) {
    if (!log.empty()) log_ = std::fopen(log.c_str(), "w");
    std::filesystem::remove(fifo);
    if (::mkfifo(fifo.c_str(), 0600) != 0) return;
    // Opened before the writer: no event is reported until one has opened it (Linux).
    fd_ = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ >= 0) thread_ = std::thread([this] { run(); });
  }
  ~MonitorTap() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) ::close(fd_);
    if (log_) std::fclose(log_);
  }
  MonitorTap(const MonitorTap&) = delete;
  MonitorTap& operator=(const MonitorTap&) = delete;
  bool ok() const { return fd_ >= 0; }
  const std::filesystem::path& path() const { return path_; }
  std::map<std::string, Heard> heard() const {
    std::lock_guard l(mu_);
    return heard_;
  }
  // Stops reading once the writer has closed (or after `seconds`).
  void finish(double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!eof_ && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }

 private:
  static std::string field(const std::string& line, const char* key) {
    const std::string k = std::string("\"") + key + "\":\"";
    const auto at = line.find(k);
    if (at == std::string::npos) return {};
    const auto from = at + k.size();
    const auto to = line.find('"', from);
    return to == std::string::npos ? std::string{} : line.substr(from, to - from);
  }
  void line(const std::string& l) {
    const std::string topic = field(l, "topic");
    const bool sample = topic == "CalibratedSample", health = topic == "Health";
    if (!sample && !health) return;
    const std::string station = field(l, "station");
    const double now = wall_now();
    if (log_) fmt::print(log_, "{:.3f} {} {}\n", now, topic, station);
    std::lock_guard lock(mu_);
    Heard& h = heard_[station];
    if (sample) {
      if (h.samples++ == 0) h.first_sample_wall = now;
    } else if (h.health++ == 0) {
      h.first_health_wall = now;
    }
  }
  void run() {
    std::string buf;
    char chunk[65536];
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const ssize_t n = ::read(fd_, chunk, sizeof chunk);
      if (n == 0 && (p.revents & POLLHUP)) {
        eof_ = true;
        break;
      }
      if (n <= 0) continue;
      buf.append(chunk, static_cast<std::size_t>(n));
      std::size_t start = 0;
      for (auto nl = buf.find('\n'); nl != std::string::npos; nl = buf.find('\n', start)) {
        line(buf.substr(start, nl - start));
        start = nl + 1;
      }
      buf.erase(0, start);
    }
  }
  std::filesystem::path path_;
  int fd_ = -1;
  std::thread thread_;
  std::atomic<bool> stop_{false}, eof_{false};
  std::FILE* log_ = nullptr;
  mutable std::mutex mu_;
  std::map<std::string, Heard> heard_;
};

// The monitor's own account at its end, per station (stderr: "CalibratedSample STA: N received, M
// missing in K gap(s), R restart(s)").
struct SeqCount {
  long received = 0, missing = 0, gaps = 0, restarts = 0;
};
inline std::map<std::string, SeqCount> seq_counts(const std::filesystem::path& err) {
  std::map<std::string, SeqCount> out;
  std::ifstream f(err);
  std::string l;
  static const std::regex re(
      R"(^CalibratedSample (\S+): (\d+) received, (\d+) missing in (\d+) gap\(s\), (\d+) restart\(s\)$)");
  std::smatch m;
  while (std::getline(f, l))
    if (std::regex_match(l, m, re))
      out[m[1]] = {std::stol(m[2]), std::stol(m[3]), std::stol(m[4]), std::stol(m[5])};
  return out;
}

// ------------------------------------------------------------------ the run
struct Options {
  int stations = 20;
  double seconds = 60;        // from the last station's start to the stop
  int monitors = 2;           // `--partition '*'`, started before the stations
  double late_after_s = -1;   // a Health-only monitor this long after the last start (<0: seconds / 2)
  double late_window_s = 15;  // how long it listens
  double rate_hz = 10;        // the simulator's frames a second, at speed 1
  int partitions = 2;         // station k in partition "net-(k % partitions)"
  double start_interval_s = 0.1;
  double sample_every_s = 5;  // /proc
  double warmup_s = 5;        // CPU is counted from this long after the last start
  int domain = 0;
  std::filesystem::path dir;   // emptied
  std::string moura;           // the binary
  std::string shipped_config;  // config/moura-qm.toml
  std::string dds_config;      // empty: the shipped config's (the embedded loopback default)
  bool tap_log = false;        // each monitor's lines with their arrival: monitor-N.taplog
  // The monitors' nice value (absolute: `/usr/bin/nice -n` by its difference from this process's),
  // one for all or one per monitor (the late one takes the first); empty: inherited. A monitor that shares
  // the cores with the services it receives needs the CPU when they start (docs/dds.md, "Many participants on
  // one host").
  std::vector<int> monitor_nice;
  int backfill_days = 1;  // [reference] backfill_days: the minutes each station publishes at start
  // The stations' DDS peers are the monitors alone (their unicast discovery ports, participant
  // indices 0 … monitors-1: they start first on the bench's own domain), as a station on its own
  // network lists its monitoring hosts; false: every port of the host (the loopback default), so
  // that every station also discovers every other (docs/dds.md, "Many participants on one host").
  bool star = false;
};

struct ProcFigures {
  std::string name;
  pid_t pid = 0;
  double cpu_pct = NAN;      // of one core, over the measured window
  double cpu_start_s = NAN;  // CPU seconds from the process's start to the measured window
  long rss_max_kib = 0, rss_last_kib = 0, threads = 0, fds = 0;
  int exit_code = -1;
};

struct StationFigures {
  ProcFigures proc;
  std::string partition;
  double start_wall = 0;
  std::vector<double> discovered_s;  // per monitor: first sample − start (NaN: never)
  std::vector<SeqCount> seq;         // per monitor, the monitor's own count
  double late_health_s = NAN;        // the late monitor: its first Health of this station − its start
  // From the start (spawn) to the service's log line "DDS: CalibratedSample history": its participant
  // and writers made, so that discovery can begin (NaN: not found).
  double dds_up_s = NAN;
};

struct Result {
  std::string error;
  std::vector<StationFigures> stations;
  std::vector<ProcFigures> monitors;
  ProcFigures late;
  int late_heard = 0;       // stations whose Health the late monitor got
  double late_all_s = NAN;  // ... all of them, after its start
  double measured_s = 0;    // the CPU window
  double wall_s = 0;
  std::string load_start, load_end;
};

// The wall time (s) of the first line of a `moura serve` log that holds `what` (spdlog's
// "2026-12-22T07:36:11.926Z info ..."), NaN when none.
inline double log_time(const std::filesystem::path& log, const std::string& what) {
  std::ifstream f(log);
  std::string l;
  while (std::getline(f, l)) {
    if (l.find(what) == std::string::npos) continue;
    std::tm tm{};
    int ms = 0;
    if (std::sscanf(l.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d.%3dZ", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                    &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &ms) != 7)
      return NAN;
    tm.tm_year -= 1900;
    tm.tm_mon -= 1;
    return static_cast<double>(::timegm(&tm)) + ms / 1000.0;
  }
  return NAN;
}

inline std::string tail_of(const std::filesystem::path& p, std::size_t n = 1500) {
  std::ifstream f(p, std::ios::binary);
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return s.size() > n ? s.substr(s.size() - n) : s;
}

// The loopback default (or `dds_config`) with the monitors' unicast discovery ports as the only peers
// (Cyclone's default port mapping: 7400 + 250·domain + 10 + 2·index).
inline std::string star_config(const Options& o) {
  std::string peers;
  for (int m = 0; m < o.monitors; ++m)
    peers += fmt::format("<Peer Address=\"127.0.0.1:{}\"/>", 7400 + 250 * o.domain + 10 + 2 * m);
  std::string xml = o.dds_config.empty() ? std::string(dds::kLoopbackConfig) : o.dds_config;
  const std::string from = "<Peers><Peer Address=\"127.0.0.1\"/></Peers>";
  const auto at = xml.find(from);
  if (at != std::string::npos) xml.replace(at, from.size(), "<Peers>" + peers + "</Peers>");
  return xml;
}

inline Config station_config(const Options& o, int k, const std::filesystem::path& dir,
                             const std::string& ref) {
  Config c;
  if (const ConfigResult r = load_config(o.shipped_config, c); !r) return c;
  StationConfig& st = c.station;
  st.name = fmt::format("ST{:03d}", k + 1);
  st.store.path = (dir / "moura.db").string();
  st.store.raw_dir = (dir / "raw").string();
  st.report.dir = (dir / "reports").string();
  st.dds.domain_id = o.domain;
  st.dds.partition = fmt::format("net-{}", k % std::max(1, o.partitions));
  if (!o.dds_config.empty()) st.dds.config = o.dds_config;
  if (o.star) st.dds.config = star_config(o);
  st.input.kind = InputKind::simulator;
  st.input.start = parse_iso8601("2013-02-21T00:00:00Z");
  st.input.speed = 1;
  c.simulator.rate_hz = o.rate_hz;
  st.reference.base_url = ref;
  st.reference.backfill_days = o.backfill_days;
  st.reference.attempts = 2;
  st.reference.backoff_initial_s = 0.1;
  st.reference.backoff_max_s = 1;
  st.reference.http.total_timeout_s = 5;
  return c;
}

inline Result run(const Options& o) {
  namespace fs = std::filesystem;
  Result r;
  r.load_start = loadavg();
  const double t0 = wall_now();
  std::error_code ec;
  fs::remove_all(o.dir, ec);
  fs::create_directories(o.dir);
  {
    Config probe;
    if (const ConfigResult cr = load_config(o.shipped_config, probe); !cr) {
      r.error = cr.error->to_string();
      return r;
    }
  }
  Config first;
  load_config(o.shipped_config, first);
  ReferenceServer ref(first.simulator.field, 1, kStart);

  const std::string domain = std::to_string(o.domain);
  // Monitor m's command line (the late one: m = 0's nice), under `nice -n` when asked.
  const auto monitor_args = [&](std::vector<std::string> a, int m) {
    if (!o.dds_config.empty()) {
      a.push_back("--dds-config");
      a.push_back(o.dds_config);
    }
    if (!o.monitor_nice.empty()) {
      const auto k = std::min(static_cast<std::size_t>(m), o.monitor_nice.size() - 1);
      const int by = o.monitor_nice[k] - ::getpriority(PRIO_PROCESS, 0);
      a.insert(a.begin(), {"/usr/bin/nice", "-n", std::to_string(by)});
    }
    return a;
  };
  // The monitors first: every station's start is then a discovery.
  std::vector<std::unique_ptr<MonitorTap>> taps;
  std::vector<std::unique_ptr<Process>> monitors;
  for (int m = 0; m < o.monitors; ++m) {
    taps.push_back(std::make_unique<MonitorTap>(
        o.dir / fmt::format("monitor-{}.fifo", m + 1),
        o.tap_log ? o.dir / fmt::format("monitor-{}.taplog", m + 1) : std::filesystem::path{}));
    if (!taps.back()->ok()) {
      r.error = "cannot make the FIFO " + taps.back()->path().string();
      return r;
    }
    monitors.push_back(std::make_unique<Process>(
        monitor_args({o.moura, "monitor", "--json", "--domain", domain, "--partition", "*"}, m),
        std::vector<std::string>{}, taps.back()->path(), o.dir / fmt::format("monitor-{}.err", m + 1)));
  }
  std::this_thread::sleep_for(std::chrono::seconds(1));

  std::vector<std::unique_ptr<Process>> serves;
  r.stations.resize(static_cast<std::size_t>(o.stations));
  for (int k = 0; k < o.stations; ++k) {
    const fs::path dir = o.dir / fmt::format("ST{:03d}", k + 1);
    fs::create_directories(dir);
    const Config c = station_config(o, k, dir, ref.base_url());
    std::ofstream(dir / "station.toml", std::ios::binary | std::ios::trunc) << to_toml(c);
    StationFigures& s = r.stations[static_cast<std::size_t>(k)];
    s.proc.name = c.station.name;
    s.partition = c.station.dds.partition;
    s.start_wall = wall_now();
    serves.push_back(std::make_unique<Process>(
        std::vector<std::string>{o.moura, "serve", "--config", (dir / "station.toml").string()},
        std::vector<std::string>{}, dir / "serve.out", dir / "serve.err"));
    s.proc.pid = serves.back()->pid();
    std::this_thread::sleep_for(std::chrono::duration<double>(o.start_interval_s));
  }
  const double last_start = wall_now();

  // Every process, sampled from /proc until the stop.
  std::vector<ProcFigures*> all;
  for (auto& s : r.stations)
    all.push_back(&s.proc);
  r.monitors.resize(monitors.size());
  for (std::size_t m = 0; m < monitors.size(); ++m) {
    r.monitors[m].name = fmt::format("monitor-{}", m + 1);
    r.monitors[m].pid = monitors[m]->pid();
    all.push_back(&r.monitors[m]);
  }
  std::map<pid_t, double> cpu_from;
  double measure_from = 0;
  const auto sample_all = [&](bool last) {
    for (ProcFigures* p : all) {
      const ProcSample ps = proc_sample(p->pid);
      if (!ps.ok) continue;
      p->rss_max_kib = std::max(p->rss_max_kib, ps.rss_kib);
      p->rss_last_kib = ps.rss_kib;
      p->threads = ps.threads;
      p->fds = ps.fds;
      if (measure_from > 0 && !cpu_from.count(p->pid)) {
        cpu_from[p->pid] = ps.cpu_s;
        p->cpu_start_s = ps.cpu_s;
      }
      if (last && cpu_from.count(p->pid))
        p->cpu_pct = 100 * (ps.cpu_s - cpu_from[p->pid]) / (wall_now() - measure_from);
    }
  };

  const double late_at = last_start + (o.late_after_s < 0 ? o.seconds / 2 : o.late_after_s);
  const double stop_at = last_start + o.seconds;
  std::unique_ptr<MonitorTap> late_tap;
  std::unique_ptr<Process> late;
  double late_start = 0, next_sample = wall_now();
  while (wall_now() < stop_at) {
    const double now = wall_now();
    if (measure_from == 0 && now >= last_start + o.warmup_s) {
      measure_from = now;
      sample_all(false);
    }
    if (!late && now >= late_at) {
      late_tap = std::make_unique<MonitorTap>(o.dir / "monitor-late.fifo");
      late_start = wall_now();
      late = std::make_unique<Process>(
          monitor_args({o.moura, "monitor", "--json", "--domain", domain, "--partition", "*", "--topic",
                        "Health", "--duration", fmt::format("{}", o.late_window_s)},
                       0),
          std::vector<std::string>{}, late_tap->path(), o.dir / "monitor-late.err");
      r.late.name = "monitor-late";
      r.late.pid = late->pid();
    }
    if (now >= next_sample) {
      sample_all(false);
      if (late && late->running()) {
        const ProcSample ps = proc_sample(late->pid());
        if (ps.ok) r.late.rss_max_kib = std::max(r.late.rss_max_kib, ps.rss_kib);
      }
      next_sample += o.sample_every_s;
    }
    for (std::size_t k = 0; k < serves.size(); ++k)
      if (!serves[k]->running()) {
        r.error = fmt::format("{} ended early (exit {}):\n{}", r.stations[k].proc.name, serves[k]->wait(0),
                              tail_of(o.dir / r.stations[k].proc.name / "serve.err"));
        break;
      }
    for (std::size_t m = 0; m < monitors.size() && r.error.empty(); ++m)
      if (!monitors[m]->running())
        r.error = fmt::format("monitor-{} ended early:\n{}", m + 1,
                              tail_of(o.dir / fmt::format("monitor-{}.err", m + 1)));
    if (!r.error.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  sample_all(true);
  r.measured_s = measure_from > 0 ? wall_now() - measure_from : 0;

  // The monitors stop first (SIGTERM: they print their counts), then the stations.
  for (std::size_t m = 0; m < monitors.size(); ++m) {
    r.monitors[m].exit_code = monitors[m]->stop(10);
    taps[m]->finish(5);
  }
  if (late) {
    r.late.exit_code = late->wait(o.late_window_s + 10);
    if (r.late.exit_code < 0) r.late.exit_code = late->stop(5);
    late_tap->finish(5);
  }
  for (std::size_t k = 0; k < serves.size(); ++k)
    ::kill(serves[k]->pid(), SIGTERM);
  for (std::size_t k = 0; k < serves.size(); ++k)
    r.stations[k].proc.exit_code = serves[k]->stop(15);

  for (auto& s : r.stations)
    s.dds_up_s = log_time(o.dir / s.proc.name / "serve.err", "DDS: CalibratedSample history") - s.start_wall;
  for (std::size_t m = 0; m < monitors.size(); ++m) {
    const auto heard = taps[m]->heard();
    const auto counts = seq_counts(o.dir / fmt::format("monitor-{}.err", m + 1));
    for (auto& s : r.stations) {
      const auto h = heard.find(s.proc.name);
      s.discovered_s.push_back(
          h == heard.end() || h->second.samples == 0 ? NAN : h->second.first_sample_wall - s.start_wall);
      const auto c = counts.find(s.proc.name);
      s.seq.push_back(c == counts.end() ? SeqCount{} : c->second);
    }
  }
  if (late_tap) {
    const auto heard = late_tap->heard();
    double all_at = 0;
    for (auto& s : r.stations) {
      const auto h = heard.find(s.proc.name);
      if (h == heard.end() || h->second.health == 0) continue;
      ++r.late_heard;
      s.late_health_s = h->second.first_health_wall - late_start;
      all_at = std::max(all_at, s.late_health_s);
    }
    if (r.late_heard == o.stations) r.late_all_s = all_at;
  }
  r.wall_s = wall_now() - t0;
  r.load_end = loadavg();
  return r;
}

// The figures, one line per station and a summary; `problems` gets every check that failed.
struct Checks {
  double discovery_limit_s = 10;
  double cpu_limit_pct = NAN;  // NaN: not judged (a test: speed goals are the benchmark's)
  double rss_limit_mib = NAN;
};

inline std::vector<std::string> judge(const Options& o, const Result& r, const Checks& c) {
  std::vector<std::string> problems;
  if (!r.error.empty()) problems.push_back(r.error);
  for (const auto& s : r.stations) {
    for (std::size_t m = 0; m < s.discovered_s.size(); ++m) {
      if (!(s.discovered_s[m] <= c.discovery_limit_s))
        problems.push_back(fmt::format("{}: monitor-{} heard its first sample after {:.2f} s (limit {} s)",
                                       s.proc.name, m + 1, s.discovered_s[m], c.discovery_limit_s));
      const SeqCount& q = s.seq[m];
      if (q.received == 0 || q.missing != 0 || q.restarts != 0)
        problems.push_back(
            fmt::format("{}: monitor-{} counted {} received, {} missing in {} gap(s), {} restart(s)",
                        s.proc.name, m + 1, q.received, q.missing, q.gaps, q.restarts));
      // At the simulator's rate from its discovery to the stop, at least nine tenths.
      const double expected = o.rate_hz * (o.seconds + (r.stations.back().start_wall - s.start_wall) -
                                           (std::isnan(s.discovered_s[m]) ? 0 : s.discovered_s[m]));
      if (static_cast<double>(q.received) < 0.9 * expected)
        problems.push_back(fmt::format("{}: monitor-{} received {} sample(s), about {:.0f} expected",
                                       s.proc.name, m + 1, q.received, expected));
    }
    if (s.proc.exit_code != 0)
      problems.push_back(fmt::format("{}: serve stopped with exit {}", s.proc.name, s.proc.exit_code));
    if (!std::isnan(c.cpu_limit_pct) && !(s.proc.cpu_pct <= c.cpu_limit_pct))
      problems.push_back(
          fmt::format("{}: {:.2f} % of a core (goal < {} %)", s.proc.name, s.proc.cpu_pct, c.cpu_limit_pct));
    if (!std::isnan(c.rss_limit_mib) && !(static_cast<double>(s.proc.rss_max_kib) / 1024 <= c.rss_limit_mib))
      problems.push_back(fmt::format("{}: VmRSS up to {:.1f} MiB (goal < {} MiB)", s.proc.name,
                                     static_cast<double>(s.proc.rss_max_kib) / 1024, c.rss_limit_mib));
  }
  if (r.late_heard != o.stations)
    problems.push_back(
        fmt::format("the late monitor got the Health of {} of {} stations", r.late_heard, o.stations));
  for (const auto& m : r.monitors)
    if (m.exit_code != 0) problems.push_back(fmt::format("{} stopped with exit {}", m.name, m.exit_code));
  return problems;
}

inline double median(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return std::isnan(x); }), v.end());
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

inline std::string discovered(const StationFigures& s) {
  std::string t;
  for (double d : s.discovered_s)
    t += (t.empty() ? "" : "/") + fmt::format("{:.2f}", d);
  return t;
}

inline void print(std::FILE* out, const Options& o, const Result& r, bool per_station) {
  std::vector<double> disc, up, after_up, cpu, rss;
  long received = 0, missing = 0, restarts = 0;
  for (const auto& s : r.stations) {
    for (double d : s.discovered_s) {
      disc.push_back(d);
      after_up.push_back(d - s.dds_up_s);
    }
    up.push_back(s.dds_up_s);
    cpu.push_back(s.proc.cpu_pct);
    rss.push_back(static_cast<double>(s.proc.rss_max_kib) / 1024);
    for (const auto& q : s.seq) {
      received += q.received;
      missing += q.missing;
      restarts += q.restarts;
    }
    if (per_station)
      fmt::print(
          out,
          "  {} {} pid {} DDS up {:.2f} s, discovered {} s, CPU {:.2f} s at start then {:.2f} %, VmRSS max "
          "{:.1f} MiB, threads {}, fds {}\n",
          s.proc.name, s.partition, s.proc.pid, s.dds_up_s, discovered(s), s.proc.cpu_start_s, s.proc.cpu_pct,
          static_cast<double>(s.proc.rss_max_kib) / 1024, s.proc.threads, s.proc.fds);
  }
  const auto mx = [](const std::vector<double>& v) {  // NaN (never heard) wins
    double m = -INFINITY;
    for (double x : v)
      m = std::isnan(x) || std::isnan(m) ? NAN : std::max(m, x);
    return m;
  };
  fmt::print(
      out,
      "many: {} stations ({} partitions, {} Hz), {} monitors, {:.0f} s after the last start, {:.0f} s wall\n",
      o.stations, o.partitions, o.rate_hz, o.monitors, o.seconds, r.wall_s);
  fmt::print(out, "many: load average {} at the start, {} at the end\n", r.load_start, r.load_end);
  fmt::print(
      out,
      "many: discovery (first sample at a monitor − the station's start) median {:.2f} s, max {:.2f} s\n",
      median(disc), mx(disc));
  fmt::print(
      out,
      "many: of which the service's start (to its DDS participant) median {:.2f} s, max {:.2f} s; from "
      "there to the first sample median {:.2f} s, max {:.2f} s\n",
      median(up), mx(up), median(after_up), mx(after_up));
  fmt::print(out, "many: CalibratedSample at the monitors: {} received, {} missing, {} restart(s)\n",
             received, missing, restarts);
  fmt::print(out,
             "many: serve CPU % of a core over {:.0f} s: median {:.2f}, max {:.2f}; VmRSS max MiB: median "
             "{:.1f}, max {:.1f}\n",
             r.measured_s, median(cpu), mx(cpu), median(rss), mx(rss));
  for (const auto& m : r.monitors)
    fmt::print(out, "many: {} (pid {}) CPU {:.2f} % of a core, VmRSS max {:.1f} MiB\n", m.name, m.pid,
               m.cpu_pct, static_cast<double>(m.rss_max_kib) / 1024);
  fmt::print(out,
             "many: late monitor (Health only): {} of {} stations' state, all within {:.2f} s of its start\n",
             r.late_heard, o.stations, r.late_all_s);
}

}  // namespace moura::test::many
