// `moura serve` under load (ctest label `load`; docs/reliability.md): 100 Hz frames with eight
// subscribers, nothing lost on the reliable topics, latency and memory flat over the run; and a
// 30-day backlog of the reference observatory fetched and processed in under a minute.
//
// The test runs a sped-up span that fits CI (MOURA_LOAD_HOURS, default 1 simulated hour, at
// MOURA_LOAD_SPEED, default 100× real time = 10 000 frames a second); bench/serve_load_24h.sh runs
// the full simulated day with the same test. A third test stalls subscribers on purpose, for longer
// than the service's old fixed history covered, and they must still miss nothing.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <regex>
#include <thread>

#include "service/serve_support.hpp"
#include "support/many_stations.hpp"

namespace moura {
namespace {

using namespace test;  // the fixtures of serve_support.hpp

double env_or(const char* name, double fallback) {
  const char* v = std::getenv(name);
  return v ? std::stod(v) : fallback;
}

double wall_s() {
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}

// Both histories are sized for a stall of this many wall seconds: the service's CalibratedSample writer
// (`[dds] sample_history_s`, in seconds of data: times the speed-up) and the subscribers' readers.
constexpr double kStallCoverS = 2;

double sample_history_s(double speed) {
  return kStallCoverS * speed;
}
int subscriber_depth(double speed) {
  return static_cast<int>(kStallCoverS * 100 * speed);  // at 100 Hz
}

// One subscriber: a participant of its own with readers of the sample and minute topics (reliable,
// keep-last; the CalibratedSample reader `sample_depth` deep, a client's own choice) and of the state
// topics, on a thread of its own that takes as it comes.
struct Subscriber {
  explicit Subscriber(int sample_depth)
      : samples{*p, *dds::find_topic("CalibratedSample"), error, sample_depth} {}
  std::unique_ptr<dds::Participant> p = participant();
  std::string error;
  dds::Reader samples;
  dds::Reader minutes{*p, *dds::find_topic("MinuteSample"), error};
  dds::Reader health{*p, *dds::find_topic("Health"), error};
  dds::Reader estimates{*p, *dds::find_topic("OffsetDriftEstimate"), error};

  std::uint64_t received = 0, gaps = 0, missing = 0, minute_gaps = 0, minutes_received = 0,
                health_received = 0, estimates_received = 0;
  std::uint32_t first_seq = 0, last_seq = 0;
  TimeNs last_time = 0, last_minute = 0;
  // Per received sample, every tenth: (data time, wall receive time − data time / speed).
  std::vector<std::pair<TimeNs, double>> skew;
  double speed = 1;
  // The taking thread sleeps `stall_s`, `stalls` times, the first `stall_first_s` after its first
  // sample and then every `stall_every_s` (wall): a client descheduled or busy while samples arrive.
  double stall_first_s = 0, stall_every_s = 0, stall_s = 0;
  int stalls = 0, stalled = 0;

  // Cyclone's own account of the CalibratedSample reader. 0.10.2 counts neither a sample its reader
  // history overwrote nor one the writer no longer had (a GAP): only the seq numbers show those.
  std::uint32_t samples_lost() const {
    dds_sample_lost_status_t st{};
    return dds_get_sample_lost_status(samples.handle(), &st) == DDS_RETCODE_OK ? st.total_count : ~0u;
  }
  std::uint32_t samples_rejected() const {
    dds_sample_rejected_status_t st{};
    return dds_get_sample_rejected_status(samples.handle(), &st) == DDS_RETCODE_OK ? st.total_count : ~0u;
  }

  std::atomic<bool> stop{false};
  std::thread thread;

  void start(double s) {
    speed = s;
    thread = std::thread([this] { run(); });
  }
  void finish() {
    stop = true;
    if (thread.joinable()) thread.join();
  }

  template <class T, class F>
  int drain(dds::Reader& r, F&& on) {
    void* buf[256] = {};
    dds_sample_info_t info[256];
    const dds_return_t n = dds_take(r.handle(), buf, info, 256, 256);
    for (dds_return_t i = 0; i < n; ++i)
      if (info[i].valid_data) on(*static_cast<const T*>(buf[i]));
    if (n > 0) dds_return_loan(r.handle(), buf, n);
    return n > 0 ? n : 0;
  }

  void run() {
    double first = 0, next_stall = 0;
    while (!stop) {
      if (stalled < stalls && first > 0 && wall_s() >= next_stall) {
        std::this_thread::sleep_for(std::chrono::duration<double>(stall_s));
        ++stalled;
        next_stall = wall_s() + stall_every_s;
      }
      if (first == 0 && received > 0) {
        first = wall_s();
        next_stall = first + stall_first_s;
      }
      int n = drain<moura_CalibratedSample>(samples, [&](const moura_CalibratedSample& s) {
        const double now = wall_s();
        if (received > 0 && s.seq != last_seq + 1) {
          ++gaps;
          missing += static_cast<std::uint32_t>(s.seq - last_seq - 1);
        }
        if (received == 0) first_seq = s.seq;
        if (received % 10 == 0)
          skew.emplace_back(s.time_ns, now - static_cast<double>(s.time_ns - kStart) * 1e-9 / speed);
        ++received;
        last_seq = s.seq;
        last_time = s.time_ns;
      });
      n += drain<moura_MinuteSample>(minutes, [&](const moura_MinuteSample& m) {
        if (minutes_received > 0 && m.time_ns != last_minute + 60 * kNsPerSecond) ++minute_gaps;
        ++minutes_received;
        last_minute = m.time_ns;
      });
      n += drain<moura_Health>(health, [&](const moura_Health&) { ++health_received; });
      n += drain<moura_OffsetDriftEstimate>(estimates,
                                            [&](const moura_OffsetDriftEstimate&) { ++estimates_received; });
      if (n == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  }
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

// 100 Hz frames for MOURA_LOAD_HOURS simulated hours with eight subscribers: every CalibratedSample
// and MinuteSample reaches every subscriber (seq and minutes continuous), and the latency percentiles
// and the service's resident memory stay flat from the first part of the run to the last.
TEST(Load, HundredHertzWithEightSubscribers) {
#ifdef MOURA_SANITIZED
  // The sanitized service is about four times slower: at 100x it falls behind (losing nothing, but
  // its latency grows past the limit); at 25x it keeps up. The same 36 s of wall time.
  const double hours = env_or("MOURA_LOAD_HOURS", 0.25);
  const double speed = env_or("MOURA_LOAD_SPEED", 25);
#else
  const double hours = env_or("MOURA_LOAD_HOURS", 1);
  const double speed = env_or("MOURA_LOAD_SPEED", 100);
#endif
  constexpr int kSubscribers = 8;
  TempDir dir;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.config.simulator.rate_hz = 100;
  st.config.station.health_interval_s = 1;
  st.config.station.dds.sample_history_s = sample_history_s(speed);
  st.write();

  std::vector<std::unique_ptr<Subscriber>> subs;
  for (int i = 0; i < kSubscribers; ++i) {
    subs.push_back(std::make_unique<Subscriber>(subscriber_depth(speed)));
    ASSERT_TRUE(subs.back()->samples.ok() && subs.back()->minutes.ok()) << subs.back()->error;
    subs.back()->start(speed);
  }
  const TimeNs end = kStart + static_cast<TimeNs>(hours * 3600e9);
  ref.restart_clock(kStart);
  const double t0 = wall_s();
  Background serve(st.serve_args(), dir / "out", dir / "err");
  // The service's memory, sampled against the data time the subscribers have reached.
  std::vector<std::pair<TimeNs, long>> rss;
  const double budget_s = hours * 3600 / speed * 3 + 60;
  while (wall_s() - t0 < budget_s && serve.running()) {
    const TimeNs at = subs[0]->last_time;
    if (at >= end) break;
    if (at > 0) rss.emplace_back(at, rss_kib(serve.pid()));
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  const double wall = wall_s() - t0;
  ASSERT_GE(subs[0]->last_time, end) << "the service did not reach the end in " << budget_s << " s\n"
                                     << read_all(dir / "err");
  ::kill(serve.pid(), SIGTERM);
  EXPECT_EQ(serve.wait(30), 0) << read_all(dir / "err");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  for (auto& s : subs)
    s->finish();

  // Nothing lost on the reliable topics, for every subscriber.
  double min_skew = INFINITY;
  for (auto& s : subs)
    for (const auto& [t, k] : s->skew)
      min_skew = std::min(min_skew, k);
  for (int i = 0; i < kSubscribers; ++i) {
    const Subscriber& s = *subs[i];
    EXPECT_EQ(s.gaps, 0u) << "subscriber " << i << " missed " << s.missing << " samples in " << s.gaps
                          << " gap(s)";
    EXPECT_EQ(s.received, static_cast<std::uint64_t>(s.last_seq - s.first_seq) + 1) << "subscriber " << i;
    EXPECT_EQ(s.samples_lost(), 0u) << "subscriber " << i;
    EXPECT_EQ(s.samples_rejected(), 0u) << "subscriber " << i;
    EXPECT_LE(s.first_seq, 100u * 5) << "subscriber " << i << " came late (discovery)";
    EXPECT_EQ(s.minute_gaps, 0u) << "subscriber " << i;
    EXPECT_GE(s.minutes_received, static_cast<std::uint64_t>(hours * 60) - 3) << "subscriber " << i;
    EXPECT_GT(s.health_received, 0u) << "subscriber " << i;
  }
  // Latency: receive time against the frame's place on the simulated clock, relative to the fastest
  // sample of the run (the service's clock origin is not visible to the test); in quarters of the run.
  std::printf("load: %g simulated h at %g x (%.0f frames/s), %d subscribers, %.1f s wall\n", hours, speed,
              100 * speed, kSubscribers, wall);
  std::uint64_t missing = 0, lost = 0, rejected = 0;
  for (auto& s : subs) {
    missing += s->missing;
    lost += s->samples_lost();
    rejected += s->samples_rejected();
  }
  std::printf(
      "load: histories %d samples (writer), %d (each reader); samples missing %llu, "
      "sample_lost %llu, sample_rejected %llu (all subscribers)\n",
      dds::sample_history(st.config), subscriber_depth(speed), static_cast<unsigned long long>(missing),
      static_cast<unsigned long long>(lost), static_cast<unsigned long long>(rejected));
  std::array<std::vector<double>, 4> quarter;
  for (auto& s : subs)
    for (const auto& [t, k] : s->skew) {
      const double f = static_cast<double>(t - kStart) / static_cast<double>(end - kStart);
      quarter[std::clamp(static_cast<int>(f * 4), 0, 3)].push_back((k - min_skew) * 1e3);
    }
  std::array<double, 4> p99{};  // ms
  for (int q = 0; q < 4; ++q) {
    p99[q] = percentile(quarter[q], 0.99);
    std::printf("load: quarter %d latency ms p50 %.2f p90 %.2f p99 %.2f max %.2f (%zu samples)\n", q + 1,
                percentile(quarter[q], 0.5), percentile(quarter[q], 0.9), p99[q], percentile(quarter[q], 1.0),
                quarter[q].size());
  }
  std::array<std::vector<double>, 4> rss_q;  // MiB
  for (const auto& [t, kib] : rss) {
    const double f = static_cast<double>(t - kStart) / static_cast<double>(end - kStart);
    rss_q[std::clamp(static_cast<int>(f * 4), 0, 3)].push_back(static_cast<double>(kib) / 1024);
  }
  std::array<double, 4> rss_max{}, rss_median{};
  for (int q = 0; q < 4; ++q) {
    rss_max[q] = percentile(rss_q[q], 1.0);
    rss_median[q] = percentile(rss_q[q], 0.5);
  }
  std::printf("load: service VmRSS MiB, max per quarter: %.1f %.1f %.1f %.1f; median %.1f %.1f %.1f %.1f\n",
              rss_max[0], rss_max[1], rss_max[2], rss_max[3], rss_median[0], rss_median[1], rss_median[2],
              rss_median[3]);
  std::fflush(stdout);
  // Flat: the last quarter no worse than the second (past the start-up) beyond what a shared machine's
  // scheduling explains; memory bounded by the comparison's windows and the writer's history, not the
  // run. The history fills within seconds and its memory then comes and goes by tens of MiB at these
  // rates, and once in a run it may step up by ≈ 78 MiB (106 → 184 MiB) and stay there, at a random
  // time (docs/reliability.md): a step that stays is not growth. So the last quarter's median is held
  // against the highest VmRSS of the three quarters before it, and every sample against an absolute
  // bound above the full simulated day's plateau (264 MiB, bench/serve_load_24h.sh); growth over a
  // month is the soak's (bench_serve_many --soak).
  EXPECT_LT(percentile(quarter[3], 0.5), 100.0) << "the service falls behind the frames";
  EXPECT_LT(p99[3], 2 * p99[1] + 50) << "latency grows over the run";
  EXPECT_LT(rss_median[3], std::max({rss_max[0], rss_max[1], rss_max[2]}) + 32)
      << "memory grows over the run";
#ifndef MOURA_SANITIZED  // under ASan, VmRSS is mostly its quarantine and shadow, not the service's own
  EXPECT_LT(*std::max_element(rss_max.begin(), rss_max.end()), 320.0) << "memory past its bound";
#endif
}

// A participant whose CalibratedSample listener sleeps `stall_s`, `stalls` times, the first
// `first_s` after its first sample and then every `every_s` (wall). Listeners run on Cyclone's receive
// thread, which every participant of this process shares: while it sleeps none of them hears anything,
// the socket's buffer overflows, and what the kernel dropped must come again from the service's writer.
class ReceiveStall {
 public:
  ReceiveStall(double first_s, double every_s, double stall_s, int stalls)
      : first_s_(first_s), every_s_(every_s), stall_s_(stall_s), stalls_(stalls) {
    dds_listener_t* l = dds_create_listener(this);
    dds_lset_data_available(l, &ReceiveStall::on_data);
    reader_ =
        dds_create_reader(p_->subscriber(), p_->topic(*dds::find_topic("CalibratedSample")), nullptr, l);
    dds_delete_listener(l);
  }
  ~ReceiveStall() {
    if (reader_ > 0) dds_delete(reader_);
  }
  bool ok() const { return reader_ > 0; }
  int stalled() const { return stalled_; }

 private:
  static void on_data(dds_entity_t reader, void* arg) {
    auto* self = static_cast<ReceiveStall*>(arg);
    void* buf[256] = {};
    dds_sample_info_t info[256];
    const dds_return_t n = dds_take(reader, buf, info, 256, 256);
    if (n > 0) dds_return_loan(reader, buf, n);
    const double now = wall_s();
    if (self->next_ == 0) self->next_ = now + self->first_s_;
    if (self->stalled_ < self->stalls_ && now >= self->next_) {
      std::this_thread::sleep_for(std::chrono::duration<double>(self->stall_s_));
      ++self->stalled_;
      self->next_ = wall_s() + self->every_s_;
    }
  }
  std::unique_ptr<dds::Participant> p_ = participant();
  double first_s_, every_s_, stall_s_;
  int stalls_;
  std::atomic<int> stalled_{0};
  double next_ = 0;  // only on the receive thread
  dds_entity_t reader_ = 0;
};

// Stalls longer than the service's old fixed CalibratedSample history (1000 samples: 0.1 s at 10 000
// frames a second) covered, and nothing lost: one subscriber's taking thread sleeps 0.5 s three times
// (its reader history holds what arrives meanwhile), and this process's receive thread sleeps 0.5 s
// three times (nobody here hears anything; the service's writer history resends). 12 s of frames.
TEST(Load, StalledSubscribersMissNothing) {
#ifdef MOURA_SANITIZED
  const double speed = 25;  // 2 500 frames a second: a 0.5 s stall still outlasts the old 1000
#else
  const double speed = 100;
#endif
  TempDir dir;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.config.simulator.rate_hz = 100;
  st.config.station.dds.sample_history_s = sample_history_s(speed);
  st.write();

  Subscriber steady(subscriber_depth(speed)), slow(subscriber_depth(speed));
  ASSERT_TRUE(steady.samples.ok() && slow.samples.ok()) << steady.error << slow.error;
  slow.stall_first_s = 1;
  slow.stall_every_s = 3;
  slow.stall_s = 0.5;
  slow.stalls = 3;
  ReceiveStall receive(2.5, 3, 0.5, 3);
  ASSERT_TRUE(receive.ok());
  steady.start(speed);
  slow.start(speed);
  const TimeNs end = kStart + static_cast<TimeNs>(12 * speed * 1e9);
  ref.restart_clock(kStart);
  Background serve(st.serve_args(), dir / "out", dir / "err");
  const bool reached = wait_for(60, [&] { return steady.last_time >= end && slow.last_time >= end; });
  ::kill(serve.pid(), SIGTERM);
  EXPECT_EQ(serve.wait(30), 0) << read_all(dir / "err");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  steady.finish();
  slow.finish();
  ASSERT_TRUE(reached) << "the subscribers did not reach 12 s of frames in 60 s\n" << read_all(dir / "err");
  EXPECT_EQ(slow.stalled, 3) << "the slow subscriber's own stalls";
  EXPECT_EQ(receive.stalled(), 3) << "the receive thread's stalls";
  for (const Subscriber* s : {&steady, &slow}) {
    const char* who = s == &steady ? "steady" : "slow";
    EXPECT_EQ(s->gaps, 0u) << who << " missed " << s->missing << " samples in " << s->gaps << " gap(s)";
    EXPECT_EQ(s->received, static_cast<std::uint64_t>(s->last_seq - s->first_seq) + 1) << who;
    EXPECT_LE(s->first_seq, 100u * 5) << who << " came late (discovery)";
    EXPECT_EQ(s->samples_lost(), 0u) << who;
    EXPECT_EQ(s->samples_rejected(), 0u) << who;
    std::printf("stalls: %s received %llu (seq %u..%u), missing %llu, sample_lost %u, sample_rejected %u\n",
                who, static_cast<unsigned long long>(s->received), s->first_seq, s->last_seq,
                static_cast<unsigned long long>(s->missing), s->samples_lost(), s->samples_rejected());
  }
  std::fflush(stdout);
}

// A station whose store has no reference data and backfill_days = 30: the reference thread fetches
// the 30 days (and today) from the server and hands every minute to the comparison within a minute.
TEST(Load, ThirtyDayBacklogInUnderAMinute) {
  TempDir dir;
  const double speed = 1;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.config.station.reference.backfill_days = 30;
  st.config.station.reference.http.total_timeout_s = 30;
  st.write();
  // The server an hour ahead of the station: the 30 days before the start are all published.
  ref.restart_clock(kStart + 3600 * kNsPerSecond);
  const double t0 = wall_s();
  Background serve(st.serve_args(), dir / "out", dir / "err");
  const std::int64_t today = kStart / kNsPerDay;
  std::size_t stored = 0;
  std::uint64_t handed = 0;
  const std::regex handed_re("reference SPT: (\\d+) new minute");
  const bool done = wait_for(70, [&] {
    handed = 0;
    const std::string log = read_all(dir / "err");
    for (std::sregex_iterator it(log.begin(), log.end(), handed_re), e; it != e; ++it)
      handed += std::stoull((*it)[1]);
    if (handed < 30 * 1440 || !std::filesystem::exists(st.db)) return false;
    std::string e;
    auto db = Store::open(st.db.string(), e, true);
    if (!db) return false;
    stored = db->reference_minutes("SPT", (today - 30) * kNsPerDay, today * kNsPerDay).size();
    int complete = 0;
    for (const FetchDayRow& r : db->fetch_days("SPT"))
      if (r.day >= today - 30 && r.day < today && r.minutes >= 1440) ++complete;
    return stored == 30u * 1440 && complete == 30;
  });
  const double wall = wall_s() - t0;
  std::printf("backlog: 30 days (%zu minutes stored, %llu handed to the comparison) in %.2f s wall\n", stored,
              static_cast<unsigned long long>(handed), wall);
  std::fflush(stdout);
  ASSERT_TRUE(done) << read_all(dir / "err");
  EXPECT_LT(wall, 60.0);
  ::kill(serve.pid(), SIGTERM);
  EXPECT_EQ(serve.wait(20), 0) << read_all(dir / "err");
  int requests = 0;
  for (const std::string& r : ref.requests())
    if (r.find("GetData") != std::string::npos) ++requests;
  EXPECT_LE(requests, 31 + 5) << "one request a day, and a few for today";
}

// Many stations on one host (issue 13), the small version of bench/serve_many_bench.cpp: ten `moura
// serve` (simulated 10 Hz, one domain, two partitions) and a `moura monitor --partition '*'` started
// before them, and a monitor of Health alone that joins late. Every station heard by the monitor
// within 10 s of its start, no seq missing and no restart by the monitor's own count, every station's
// samples at its rate, the late monitor gets every station's Health, every process stops cleanly.
TEST(Load, TenStationsAndAMonitor) {
  TempDir dir;
  many::Options o;
  o.stations = 10;
  o.monitors = 1;
  o.seconds = env_or("MOURA_MANY_SECONDS", 20);
  o.late_after_s = 6;
  o.late_window_s = 8;
  o.domain = test_domain_id();
  o.dir = dir / "many";
  o.moura = moura_binary();
  o.shipped_config = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  const many::Result r = many::run(o);
  many::print(stdout, o, r, true);
  std::fflush(stdout);
  many::Checks c;
#ifdef MOURA_SANITIZED
  c.discovery_limit_s = 20;  // ten sanitized services start on two cores at once (a second or two each)
#endif
  for (const std::string& p : many::judge(o, r, c))
    ADD_FAILURE() << p;
}

// A participant that finds every automatic participant index of the host taken says so in one line
// that names the cause and the knob, and exits 1 (Cyclone's dds_create_domain gives a bare "Error
// (-1)"): `moura monitor` and `moura serve`, with a configuration of one index (Cyclone takes those
// below the maximum) while the test holds it.
TEST(Load, NoFreeParticipantIndexIsOneClearLineAndExitOne) {
  TempDir dir;
  std::string xml = dds::kLoopbackConfig;
  const std::string knob = "<MaxAutoParticipantIndex>119<";
  ASSERT_NE(xml.find(knob), std::string::npos);
  xml.replace(xml.find(knob), knob.size(), "<MaxAutoParticipantIndex>1<");  // index 0 alone
  dds::DdsConfig c;
  c.domain_id = test_domain_id();
  c.config = xml;
  std::string error;
  auto holder = dds::Participant::create(c, error);
  ASSERT_TRUE(holder) << error;
  dds::DdsConfig other = c;
  other.domain_id = c.domain_id + 1;
  std::string other_error;
  EXPECT_NE(dds::Participant::create(other, other_error), nullptr)
      << "another domain has indices of its own: " << other_error;

  // Cyclone 0.10 itself leaks two 120-byte blocks on the error path of a dds_create_domain that finds no
  // free index (LeakSanitizer, sanitized build: allocated by ddsrt_malloc, referenced by nothing when
  // dds_create_domain returns): not moura's to free. Leaks inside libddsc are suppressed for the two
  // processes this test makes fail so, and for them alone.
  const auto suppressions = dir / "lsan.supp";
  std::ofstream(suppressions) << "leak:libddsc.so\n";
  ::setenv("LSAN_OPTIONS", ("print_suppressions=0:suppressions=" + suppressions.string()).c_str(), 1);
  const RunResult m = run_moura(
      "monitor --duration 1 --domain " + std::to_string(c.domain_id) + " --dds-config '" + xml + "'", dir);
  EXPECT_EQ(m.exit_code, 1) << m.err;
  EXPECT_EQ(m.err, dds::no_free_participant_index_text(c.domain_id) + "\n") << "one line, and nothing else";
  EXPECT_NE(m.err.find("MaxAutoParticipantIndex"), std::string::npos);

  Station st(dir, 1, "http://127.0.0.1:9/GIN_V1");
  st.config.station.dds.config = xml;
  st.write();
  const RunResult s = run_moura("serve --config '" + st.config_path.string() + "'", dir);
  ::unsetenv("LSAN_OPTIONS");
  EXPECT_EQ(s.exit_code, 1) << s.err;
  EXPECT_NE(s.err.find(dds::no_free_participant_index_text(c.domain_id)), std::string::npos) << s.err;
  EXPECT_EQ(s.err.find("Error (-1)"), std::string::npos) << s.err;
  EXPECT_EQ(s.err.find("Failed to find a free participant index"), std::string::npos)
      << "Cyclone's own line is replaced by ours: " << s.err;
}

}  // namespace
}  // namespace moura
