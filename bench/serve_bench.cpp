// The live service (issue: the live service), in one command, every part bounded in time:
//  1. ddsperf ping/pong on loopback (deploy/dds/loopback.xml) at 10 Hz and 1 kHz: its per-second
//     latency percentiles (ddsperf prints half the round trip, i.e. a one-way latency);
//  2. the real `moura serve` with a TCP input: a server here on 127.0.0.1 writes raw frame lines made
//     by moura::Simulator (frame time = now) at 10 Hz and 1 kHz, and a DDS reader here takes the
//     CalibratedSamples. Latency, as the issue defines it, from the service's reading of the frame
//     (the sample's received_ns, host UTC) to its receipt here; and, to show the TCP hop, from the
//     bench's write of the line (matched by seq). Pooled p50/p99/max and, like for like with
//     ddsperf, per-second windows;
//  3. the service's CPU at 10 Hz (utime + stime from /proc/<pid>/stat over the 10 Hz run);
//  4. its resident memory through a simulated week (the simulator input sped up, a reference server
//     here serving the synthetic field), VmRSS every wall second.
//   build/bench/bench_serve [--quick] [--seconds N] [--week-days D] [--speed S] [--only latency|week]
// Not a test: the figures go to docs/benchmarks.md ("Live service").
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/synthetic_reference.hpp"
#include "support/files.hpp"
#include "support/process.hpp"
#include "support/reference_server.hpp"

namespace {

namespace fs = std::filesystem;
using namespace moura;
using Clock = std::chrono::steady_clock;
using test::read_all;

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}
TimeNs system_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
std::string tail(const fs::path& p, std::size_t n = 2000) {
  const std::string s = read_all(p);
  return s.size() > n ? s.substr(s.size() - n) : s;
}
std::string loadavg() {
  std::string s = read_all("/proc/loadavg");
  return s.substr(0, s.find(' ', s.find(' ', s.find(' ') + 1) + 1));
}

// ------------------------------------------------------------------ child processes
// Child processes: tests/support/process.hpp (Process), as the tests have them.
using Child = test::Process;

// utime + stime of a process, seconds (/proc/<pid>/stat fields 14 and 15).
double cpu_seconds(pid_t pid) {
  const std::string s = read_all(fmt::format("/proc/{}/stat", pid));
  const std::size_t close = s.rfind(')');
  if (close == std::string::npos) return -1;
  std::istringstream in(s.substr(close + 2));
  std::string field;
  unsigned long long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && in >> field; ++i) {
    if (i == 14) utime = std::stoull(field);
    if (i == 15) stime = std::stoull(field);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// A line of /proc/<pid>/status in kB (VmRSS, RssAnon, RssFile, VmHWM), -1 when absent.
long status_kb(pid_t pid, const std::string& key) {
  std::istringstream in(read_all(fmt::format("/proc/{}/status", pid)));
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key + ":", 0) == 0) return std::atol(line.c_str() + key.size() + 1);
  return -1;
}

// ------------------------------------------------------------------ statistics
// ddsperf's percentiles of one interval (latencystat_print): sorted, p = raw[n − ⌈n·(1−q)⌉].
struct Stats {
  double p50 = NAN, p90 = NAN, p99 = NAN, max = NAN, mean = NAN;
  std::size_t n = 0;
};
Stats stats_of(std::vector<double> v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  s.p50 = v[n - (n + 1) / 2];
  s.p90 = v[n - (n + 9) / 10];
  s.p99 = v[n - (n + 99) / 100];
  s.max = v.back();
  double sum = 0;
  for (double x : v)
    sum += x;
  s.mean = sum / static_cast<double>(n);
  return s;
}
double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

// Per-second windows summarised the way both sides are compared: the median over the windows of each
// window's p50 and p99, and the largest max.
struct Windows {
  double p50 = NAN, p99 = NAN, max = NAN;
  std::size_t windows = 0;
};
Windows windows_of(const std::vector<Stats>& w) {
  std::vector<double> a, b;
  Windows r;
  r.max = 0;
  for (const Stats& s : w) {
    a.push_back(s.p50);
    b.push_back(s.p99);
    r.max = std::max(r.max, s.max);
  }
  r.p50 = median(a);
  r.p99 = median(b);
  r.windows = w.size();
  return r;
}

// ------------------------------------------------------------------ ddsperf
struct DdsperfResult {
  bool ok = false;
  std::string error;
  std::vector<Stats> seconds;  // after the warm-up
};

// `ddsperf ping R` against `ddsperf pong` in another process, both confined to loopback, on their own
// domain, for `warm + seconds`; the first `warm` intervals (discovery, first samples) are left out.
DdsperfResult run_ddsperf(const fs::path& dir, int domain, double rate_hz, int seconds, int warm) {
  DdsperfResult r;
  const std::vector<std::string> env{"CYCLONEDDS_URI=file://" + std::string(MOURA_SOURCE_DIR) +
                                     "/deploy/dds/loopback.xml"};
  const std::string d = std::to_string(domain);
  const std::string rate = fmt::format("{}Hz", static_cast<int>(rate_hz));
  Child pong({"/usr/bin/ddsperf", "-i", d, "-D", std::to_string(seconds + warm + 6), "pong"}, env,
             dir / "pong.out", dir / "pong.err");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // size 192: about a CalibratedSample's serialized size (station key, 3 × 3 + 11 doubles, 2 ints).
  Child ping(
      {"/usr/bin/ddsperf", "-i", d, "-D", std::to_string(seconds + warm + 1), "ping", rate, "size", "192"},
      env, dir / "ping.out", dir / "ping.err");
  const int code = ping.wait(seconds + warm + 15);
  pong.stop(3);
  if (code != 0) {
    r.error = fmt::format("ddsperf ping exited with {}: {}{}", code, tail(dir / "ping.out", 600),
                          tail(dir / "ping.err", 600));
    return r;
  }
  std::istringstream in(read_all(dir / "ping.out"));
  std::vector<Stats> all;
  for (std::string line; std::getline(in, line);) {
    const std::size_t m = line.find(" mean ");
    if (m == std::string::npos) continue;
    Stats s;
    unsigned cnt = 0;
    double min = 0;
    if (std::sscanf(line.c_str() + m,
                    " mean %lfus min %lfus 50%% %lfus 90%% %lfus 99%% %lfus max %lfus cnt %u", &s.mean, &min,
                    &s.p50, &s.p90, &s.p99, &s.max, &cnt) != 7)
      continue;
    s.n = cnt;
    all.push_back(s);
  }
  // The warm-up, and a last interval cut short by -D.
  for (std::size_t i = static_cast<std::size_t>(warm); i < all.size(); ++i)
    if (static_cast<double>(all[i].n) >= 0.8 * rate_hz) r.seconds.push_back(all[i]);
  r.ok = !r.seconds.empty();
  if (!r.ok) r.error = "no latency lines in ddsperf's output:\n" + tail(dir / "ping.out", 600);
  return r;
}

// ------------------------------------------------------------------ the service's surroundings
Config shipped_config() {
  Config c;
  const std::string path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  if (const ConfigResult r = load_config(path, c); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    std::exit(1);
  }
  return c;
}

// The reference observatory: tests/support/reference_server.hpp, as the tests have it.
using test::ReferenceServer;

// The station: the shipped calibration, a store and raw journal in `dir`, DDS on loopback.
Config station_config(const fs::path& dir, int domain, const std::string& base_url) {
  Config c = shipped_config();
  StationConfig& st = c.station;
  st.name = "BENCH-1";
  st.store.path = (dir / "moura.db").string();
  st.store.raw_dir = (dir / "raw").string();
  st.report.dir = (dir / "reports").string();
  st.dds.domain_id = domain;
  st.reference.base_url = base_url;
  st.reference.backfill_days = 1;
  st.reference.attempts = 2;
  st.reference.backoff_initial_s = 0.1;
  st.reference.backoff_max_s = 1;
  st.reference.http.total_timeout_s = 5;
  return c;
}

Child start_serve(const fs::path& dir, const Config& c) {
  std::ofstream(dir / "station.toml", std::ios::binary | std::ios::trunc) << to_toml(c);
  return Child(
      {std::string(MOURA_BINARY_DIR) + "/moura", "serve", "--config", (dir / "station.toml").string()}, {},
      dir / "serve.out", dir / "serve.err");
}

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::path(MOURA_BINARY_DIR) / "bench" / "serve-bench" / name;
  std::error_code ec;
  fs::remove_all(d, ec);
  fs::create_directories(d);
  return d;
}

// A TCP server on 127.0.0.1 (an ephemeral port) that takes one connection: the instrument.
class InstrumentServer {
 public:
  InstrumentServer() {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    int one = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd_ < 0 || ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(fd_, 1) != 0) {
      std::perror("instrument server: bind/listen on 127.0.0.1");
      std::exit(1);
    }
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  ~InstrumentServer() {
    if (conn_ >= 0) ::close(conn_);
    ::close(fd_);
  }
  int port() const { return port_; }
  bool accept(double seconds) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(seconds * 1000)) <= 0) return false;
    conn_ = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (conn_ < 0) return false;
    // A line goes out as it is written, as from an instrument's serial-to-TCP converter.
    int one = 1;
    return ::setsockopt(conn_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one) == 0;
  }
  bool send(const std::string& s) {
    std::size_t off = 0;
    while (off < s.size()) {
      const ssize_t n = ::send(conn_, s.data() + off, s.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return false;
      off += static_cast<std::size_t>(n);
    }
    return true;
  }

 private:
  int fd_ = -1, conn_ = -1, port_ = 0;
};

bool wait_matched(const dds::Reader& r, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    if (r.matched() > 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// Takes every sample of `r` as it arrives, calling `on(sample, receive_ns)` on Cyclone's receive
// thread (a listener, as ddsperf's ping takes its pongs: no hand-over to another thread is counted),
// until stop().
template <class T>
class Taker {
 public:
  using On = std::function<void(const T&, std::int64_t)>;
  Taker(const dds::Reader& r, On on) : reader_(r.handle()), on_(std::move(on)) {
    dds_listener_t* l = dds_create_listener(this);
    dds_lset_data_available(l, &Taker::available);
    const dds_return_t rc = dds_set_listener(reader_, l);
    dds_delete_listener(l);
    if (rc != DDS_RETCODE_OK) fmt::print(stderr, "dds_set_listener: {}\n", dds::error_text(rc));
    available(reader_, this);  // what came before the listener was set
  }
  ~Taker() { stop(); }
  // Returns once no callback runs any more (dds_set_listener waits for one in progress).
  void stop() {
    if (reader_ == 0) return;
    const dds_return_t rc = dds_set_listener(reader_, nullptr);
    if (rc != DDS_RETCODE_OK) fmt::print(stderr, "dds_set_listener: {}\n", dds::error_text(rc));
    reader_ = 0;
  }

 private:
  static void available(dds_entity_t rd, void* arg) {
    Taker& self = *static_cast<Taker*>(arg);
    for (;;) {
      void* buf[64] = {};
      dds_sample_info_t info[64];
      const dds_return_t n = dds_take(rd, buf, info, 64, 64);
      if (n <= 0) {
        if (n < 0) fmt::print(stderr, "dds_take: {}\n", dds::error_text(n));
        return;
      }
      const std::int64_t t = steady_ns();
      for (dds_return_t i = 0; i < n; ++i)
        if (info[i].valid_data) self.on_(*static_cast<const T*>(buf[i]), t);
      const dds_return_t rc = dds_return_loan(rd, buf, n);
      if (rc != DDS_RETCODE_OK) fmt::print(stderr, "dds_return_loan: {}\n", dds::error_text(rc));
    }
  }
  dds_entity_t reader_;
  On on_;
};

// ------------------------------------------------------------------ latency through moura serve
struct Latencies {
  Stats pooled;
  std::vector<Stats> seconds;
};
struct ServeLatency {
  bool ok = false;
  std::string error;
  Latencies from_read;   // the service's reading of the line → receipt here (the measure)
  Latencies from_write;  // the bench's write of the line → receipt here (adds the TCP hop)
  std::size_t sent = 0, received = 0;
  double cpu_percent = NAN, cpu_window_s = 0;
  long rss_kb = 0;
};

ServeLatency run_serve_latency(int domain, double rate_hz, int seconds, int warm) {
  ServeLatency r;
  const fs::path dir = fresh_dir(fmt::format("latency-{}hz", static_cast<int>(rate_hz)));
  Config c = station_config(dir, domain, "");
  ReferenceServer ref(c.simulator.field, 1, system_ns());
  InstrumentServer instrument;
  c.station.reference.base_url = ref.base_url();
  c.station.input.kind = InputKind::tcp;
  c.station.input.host = "127.0.0.1";
  c.station.input.port = instrument.port();

  dds::DdsConfig dc;
  dc.domain_id = domain;
  std::string error;
  std::unique_ptr<dds::Participant> p = dds::Participant::create(dc, error);
  if (!p) {
    r.error = error;
    return r;
  }
  dds::Reader reader(*p, *dds::find_topic("CalibratedSample"), error);
  if (!reader.ok()) {
    r.error = error;
    return r;
  }

  const std::size_t total = static_cast<std::size_t>(rate_hz * (warm + seconds));
  const std::size_t first_measured = static_cast<std::size_t>(rate_hz * warm);
  std::vector<std::int64_t> written(total + 16, 0), received(total + 16, 0), after_read(total + 16, 0);
  Taker<moura_CalibratedSample> taker(reader, [&](const moura_CalibratedSample& s, std::int64_t t) {
    if (s.seq >= received.size() || received[s.seq] != 0) return;
    received[s.seq] = t;
    after_read[s.seq] = system_ns() - s.received_ns;
  });
  const auto fail = [&](std::string why) {
    taker.stop();
    r.error = std::move(why) + "\n" + tail(dir / "serve.err");
    return r;
  };

  Child serve = start_serve(dir, c);
  if (!instrument.accept(30)) return fail("moura serve did not connect to the instrument server");
  if (!wait_matched(reader, 30)) return fail("no CalibratedSample writer matched the reader");
  // Let the first reference fetch (a day of minutes) pass before the clock starts.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));

  SimulatorConfig sim_config = c.simulator;
  sim_config.rate_hz = rate_hz;
  Simulator sim(c.instrument, sim_config);
  std::string buf;
  const auto t0 = Clock::now();
  double cpu0 = 0;
  Clock::time_point cpu_t0;
  for (std::size_t k = 0; k < total; ++k) {
    std::this_thread::sleep_until(t0 +
                                  std::chrono::nanoseconds(static_cast<std::int64_t>(k * 1e9 / rate_hz)));
    if (k == first_measured) {
      cpu0 = cpu_seconds(serve.pid());
      cpu_t0 = Clock::now();
    }
    const TimeNs now = system_ns();
    const SimulatedFrame f = sim.next(now, synthetic_field(sim_config.field, now));
    buf.clear();
    sim.append_lines(buf, f);  // none when lost, two when repeated (the shipped rates are 0)
    if (f.frame.seq < written.size()) written[f.frame.seq] = steady_ns();
    if (!buf.empty() && !instrument.send(buf)) return fail("the service closed its input connection");
  }
  const double cpu1 = cpu_seconds(serve.pid());
  r.cpu_window_s = std::chrono::duration<double>(Clock::now() - cpu_t0).count();
  r.cpu_percent = 100 * (cpu1 - cpu0) / r.cpu_window_s;
  r.rss_kb = status_kb(serve.pid(), "VmRSS");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last samples
  taker.stop();
  const int code = serve.stop(20);
  if (code != 0) fmt::print("  (moura serve exited with {})\n", code);

  // Pooled over the measured frames, and per second of writing (as ddsperf reports).
  std::vector<double> all[2];
  std::vector<std::vector<double>> per_second[2];
  for (auto& p : per_second)
    p.resize(static_cast<std::size_t>(seconds));
  for (std::size_t k = first_measured; k < total; ++k) {
    if (written[k] == 0) continue;
    ++r.sent;
    if (received[k] == 0) continue;
    ++r.received;
    const double us[2] = {static_cast<double>(after_read[k]) * 1e-3,
                          static_cast<double>(received[k] - written[k]) * 1e-3};
    const std::size_t w = static_cast<std::size_t>(static_cast<double>(k - first_measured) / rate_hz);
    for (int m = 0; m < 2; ++m) {
      all[m].push_back(us[m]);
      if (w < per_second[m].size()) per_second[m][w].push_back(us[m]);
    }
  }
  Latencies* out[2] = {&r.from_read, &r.from_write};
  for (int m = 0; m < 2; ++m) {
    out[m]->pooled = stats_of(all[m]);
    for (auto& w : per_second[m])
      if (!w.empty()) out[m]->seconds.push_back(stats_of(std::move(w)));
  }
  r.ok = !all[0].empty();
  if (!r.ok) r.error = "no sample came back\n" + tail(dir / "serve.err");
  std::error_code ec;
  fs::remove_all(dir, ec);
  return r;
}

// ------------------------------------------------------------------ a simulated week
struct RssPoint {
  double wall_s;
  TimeNs service_time;
  long rss_kb, anon_kb, file_kb;
  std::uint32_t held_minutes;
  double frame_rate_hz;
  std::string store_state, detail;
};

struct WeekResult {
  bool ok = false;
  std::string error;
  std::vector<RssPoint> points;
  double wall_s = 0, cpu_s = 0;
  long hwm_kb = 0;
  std::uintmax_t db_bytes = 0, raw_bytes = 0;
};

WeekResult run_week(int domain, double speed, int days) {
  WeekResult r;
  const fs::path dir = fresh_dir("week");
  constexpr TimeNs kStart = 1361404800LL * kNsPerSecond;  // 2013-02-21T00:00:00Z
  Config c = station_config(dir, domain, "");
  c.station.input.kind = InputKind::simulator;
  c.station.input.start = parse_iso8601("2013-02-21T00:00:00Z");
  c.station.input.speed = speed;
  c.simulator.rate_hz = 1;
  c.station.health_interval_s = 1;

  dds::DdsConfig dc;
  dc.domain_id = domain;
  std::string error;
  std::unique_ptr<dds::Participant> p = dds::Participant::create(dc, error);
  if (!p) {
    r.error = error;
    return r;
  }
  dds::Reader health(*p, *dds::find_topic("Health"), error);
  if (!health.ok()) {
    r.error = error;
    return r;
  }
  std::mutex mu;
  moura_Health latest{};
  std::string latest_store, latest_detail;
  bool have_health = false;
  Taker<moura_Health> taker(health, [&](const moura_Health& h, std::int64_t) {
    std::lock_guard l(mu);
    latest = h;
    latest.station = latest.store_state = latest.detail = nullptr;
    latest_store = h.store_state;
    latest_detail = h.detail;
    have_health = true;
  });

  ReferenceServer ref(c.simulator.field, speed, kStart);
  c.station.reference.base_url = ref.base_url();
  Child serve = start_serve(dir, c);
  const auto t0 = Clock::now();
  const TimeNs end = kStart + days * kNsPerDay;
  const double limit_s = 2.0 * days * 86400 / speed + 30;
  for (int s = 1;; ++s) {
    std::this_thread::sleep_until(t0 + std::chrono::seconds(s));
    if (!serve.running()) {
      r.error = "moura serve ended early\n" + tail(dir / "serve.err");
      break;
    }
    RssPoint pt{};
    pt.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
    pt.rss_kb = status_kb(serve.pid(), "VmRSS");
    pt.anon_kb = status_kb(serve.pid(), "RssAnon");
    pt.file_kb = status_kb(serve.pid(), "RssFile");
    {
      std::lock_guard l(mu);
      if (!have_health) continue;
      pt.service_time = latest.time_ns;
      pt.held_minutes = latest.alignment_backlog;
      pt.frame_rate_hz = latest.frame_rate_hz;
      pt.store_state = latest_store;
      pt.detail = latest_detail;
    }
    r.points.push_back(pt);
    if (pt.service_time >= end) {
      r.ok = true;
      break;
    }
    if (pt.wall_s > limit_s) {
      r.error = fmt::format("the simulated week did not end within {:.0f} s", limit_s);
      break;
    }
  }
  r.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  r.cpu_s = cpu_seconds(serve.pid());
  r.hwm_kb = status_kb(serve.pid(), "VmHWM");
  taker.stop();
  const int code = serve.stop(30);
  if (code != 0) fmt::print("  (moura serve exited with {})\n", code);
  std::error_code ec;
  r.db_bytes = fs::file_size(dir / "moura.db", ec);
  for (const auto& e : fs::directory_iterator(dir / "raw", ec))
    r.raw_bytes += e.file_size();
  fmt::print("  requests to the reference server: {}\n", ref.requests().size());
  if (!r.ok) fmt::print("  serve log:\n{}\n", tail(dir / "serve.err"));
  fs::remove_all(dir, ec);
  return r;
}

// Least-squares slope of y over x.
double slope(const std::vector<double>& x, const std::vector<double>& y) {
  const double n = static_cast<double>(x.size());
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sx += x[i];
    sy += y[i];
    sxx += x[i] * x[i];
    sxy += x[i] * y[i];
  }
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

}  // namespace

int main(int argc, char** argv) {
  int seconds = 30, warm = 2, days = 7;
  double speed = 5000;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (a == "--quick") {
      seconds = 10;
      speed = 10000;
    } else if (a == "--seconds") {
      seconds = std::max(3, std::atoi(next().c_str()));
    } else if (a == "--week-days") {
      days = std::max(1, std::atoi(next().c_str()));
    } else if (a == "--speed") {
      speed = std::max(1.0, std::atof(next().c_str()));
    } else if (a == "--only") {
      only = next();
    } else {
      fmt::print(
          stderr,
          "usage: bench_serve [--quick] [--seconds N] [--week-days D] [--speed S] [--only latency|week]\n");
      return 2;
    }
  }
  const int pid = static_cast<int>(::getpid());
  const int moura_domain = 200 + pid % 10, ddsperf_domain = 210 + pid % 10;
  fmt::print(
      "bench_serve: load average {} at the start; {} s per latency run (+{} s warm-up), week: {} days at "
      "{}x\n",
      loadavg(), seconds, warm, days, speed);
  bool all_ok = true;

  if (only.empty() || only == "latency") {
    struct Row {
      double rate;
      DdsperfResult dds;
      ServeLatency moura;
    };
    std::vector<Row> rows;
    for (double rate : {10.0, 1000.0}) {
      Row row{rate, {}, {}};
      fmt::print("{:.0f} Hz: ddsperf ping/pong ...\n", rate);
      std::fflush(stdout);
      row.dds = run_ddsperf(fresh_dir(fmt::format("ddsperf-{}hz", static_cast<int>(rate))), ddsperf_domain,
                            rate, seconds, warm);
      if (!row.dds.ok) fmt::print("  ddsperf failed: {}\n", row.dds.error);
      fmt::print("{:.0f} Hz: moura serve (TCP input → DDS) ...\n", rate);
      std::fflush(stdout);
      row.moura = run_serve_latency(moura_domain, rate, seconds, warm);
      if (!row.moura.ok) fmt::print("  moura serve failed: {}\n", row.moura.error);
      all_ok = all_ok && row.dds.ok && row.moura.ok;
      rows.push_back(std::move(row));
    }
    fmt::print(
        "\nLatency (µs; ddsperf: half the round trip; per-second windows: median of the windows' p50 "
        "and p99, largest max). moura from reading the frame (the goal's measure), and from the bench's "
        "write of the line (adding the TCP hop)\n");
    fmt::print(
        "| rate | measure | ddsperf p50 / p99 / max | moura p50 / p99 / max (per second) "
        "| moura pooled p50 / p99 / max | samples | ratio p99 (per second) "
        "| ratio pooled p99 / ddsperf p99 |\n|---|---|---|---|---|---|---|---|\n");
    for (const Row& row : rows) {
      if (!row.dds.ok || !row.moura.ok) continue;
      const Windows d = windows_of(row.dds.seconds);
      for (const auto& [what, l] :
           {std::pair<const char*, const Latencies*>{"from reading", &row.moura.from_read},
            {"from the TCP write", &row.moura.from_write}}) {
        const Windows m = windows_of(l->seconds);
        fmt::print(
            "| {:.0f} Hz | {} | {:.0f} / {:.0f} / {:.0f} | {:.0f} / {:.0f} / {:.0f} | {:.0f} / {:.0f} / "
            "{:.0f} | "
            "{}/{} | {:.2f} | {:.2f} |\n",
            row.rate, what, d.p50, d.p99, d.max, m.p50, m.p99, m.max, l->pooled.p50, l->pooled.p99,
            l->pooled.max, row.moura.received, row.moura.sent, m.p99 / d.p99, l->pooled.p99 / d.p99);
      }
    }
    for (const Row& row : rows)
      if (row.moura.ok)
        fmt::print(
            "CPU of moura serve at {:.0f} Hz: {:.2f} % of a core over {:.1f} s (goal at 10 Hz: < 2 %); "
            "VmRSS {:.1f} MB\n",
            row.rate, row.moura.cpu_percent, row.moura.cpu_window_s, row.moura.rss_kb / 1024.0);
  }

  if (only.empty() || only == "week") {
    fmt::print("\nA simulated week: {} days at 1 Hz, {}x ...\n", days, speed);
    std::fflush(stdout);
    const WeekResult w = run_week(moura_domain, speed, days);
    if (!w.ok) fmt::print("  the week failed: {}\n", w.error);
    all_ok = all_ok && w.ok;
    if (!w.points.empty()) {
      constexpr TimeNs kStart = 1361404800LL * kNsPerSecond;
      fmt::print(
          "| simulated | wall s | VmRSS MB | RssAnon MB | RssFile MB | held minutes | frames/s (data) | "
          "store, Health detail |\n"
          "|---|---|---|---|---|---|---|---|\n");
      const auto row = [&](const RssPoint& p) {
        fmt::print("| {:.2f} d | {:.0f} | {:.1f} | {:.1f} | {:.1f} | {} | {:.2f} | {}{}{} |\n",
                   static_cast<double>(p.service_time - kStart) / 86400e9, p.wall_s, p.rss_kb / 1024.0,
                   p.anon_kb / 1024.0, p.file_kb / 1024.0, p.held_minutes, p.frame_rate_hz, p.store_state,
                   p.detail.empty() ? "" : "; ", p.detail);
      };
      row(w.points.front());
      for (int d = 1; d <= days; ++d) {
        const auto it = std::find_if(w.points.begin(), w.points.end(), [&](const RssPoint& p) {
          return p.service_time >= kStart + d * kNsPerDay;
        });
        if (it != w.points.end()) row(*it);
      }
      if (w.points.back().service_time < kStart + days * kNsPerDay) row(w.points.back());
      // The slope over the second half of the run (the first days fill the estimators' windows).
      std::vector<double> x, y;
      for (const RssPoint& p : w.points) {
        const double d = static_cast<double>(p.service_time - kStart) / 86400e9;
        if (d >= days / 2.0) {
          x.push_back(d);
          y.push_back(p.rss_kb / 1024.0);
        }
      }
      long peak = 0;
      for (const RssPoint& p : w.points)
        peak = std::max(peak, p.rss_kb);
      fmt::print(
          "VmRSS: {:.1f} MB at the start, {:.1f} MB at the end, largest sample {:.1f} MB, VmHWM {:.1f} MB; "
          "slope over days {:.1f}–{}: {:+.2f} MB/day (goal: < 50 MB and flat)\n",
          w.points.front().rss_kb / 1024.0, w.points.back().rss_kb / 1024.0, peak / 1024.0, w.hwm_kb / 1024.0,
          days / 2.0, days, x.size() >= 2 ? slope(x, y) : NAN);
      fmt::print("the week took {:.0f} s wall, {:.1f} s of CPU; store {:.1f} MB, raw journal {:.1f} MB\n",
                 w.wall_s, w.cpu_s, static_cast<double>(w.db_bytes) / 1e6,
                 static_cast<double>(w.raw_bytes) / 1e6);
    }
  }
  fmt::print("\nload average {} at the end\n", loadavg());
  return all_ok ? 0 : 1;
}
