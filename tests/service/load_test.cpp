// `moura serve` under load (ctest label `load`; docs/reliability.md): 100 Hz frames with eight
// subscribers, nothing lost on the reliable topics, latency and memory flat over the run; and a
// 30-day backlog of the reference observatory fetched and processed in under a minute.
//
// The test runs a sped-up span that fits CI (MOURA_LOAD_HOURS, default 1 simulated hour, at
// MOURA_LOAD_SPEED, default 100× real time = 10 000 frames a second); bench/serve_load_24h.sh runs
// the full simulated day with the same test.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <mutex>
#include <regex>
#include <thread>

#include "service/serve_support.hpp"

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

// One subscriber: a participant of its own with readers of the sample and minute topics (reliable,
// keep-last) and of the state topics, on a thread of its own that takes as it comes.
struct Subscriber {
  std::unique_ptr<dds::Participant> p = participant();
  std::string error;
  dds::Reader samples{*p, *dds::find_topic("CalibratedSample"), error};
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
    while (!stop) {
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
  const double hours = env_or("MOURA_LOAD_HOURS", 1);
  const double speed = env_or("MOURA_LOAD_SPEED", 100);
  constexpr int kSubscribers = 8;
  TempDir dir;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.config.simulator.rate_hz = 100;
  st.config.station.health_interval_s = 1;
  st.write();

  std::vector<std::unique_ptr<Subscriber>> subs;
  for (int i = 0; i < kSubscribers; ++i) {
    subs.push_back(std::make_unique<Subscriber>());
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
    EXPECT_LE(s.first_seq, 100u * 5) << "subscriber " << i << " came late (discovery)";
    EXPECT_EQ(s.minute_gaps, 0u) << "subscriber " << i;
    EXPECT_GE(s.minutes_received, static_cast<std::uint64_t>(hours * 60) - 3) << "subscriber " << i;
    EXPECT_GT(s.health_received, 0u) << "subscriber " << i;
  }
  // Latency: receive time against the frame's place on the simulated clock, relative to the fastest
  // sample of the run (the service's clock origin is not visible to the test); in quarters of the run.
  std::printf("load: %.1f simulated h at %g x (%.0f frames/s), %d subscribers, %.1f s wall\n", hours, speed,
              100 * speed, kSubscribers, wall);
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
  std::array<long, 4> rss_q{};
  for (const auto& [t, kib] : rss) {
    const double f = static_cast<double>(t - kStart) / static_cast<double>(end - kStart);
    long& m = rss_q[std::clamp(static_cast<int>(f * 4), 0, 3)];
    m = std::max(m, kib);
  }
  std::printf("load: service VmRSS MiB, max per quarter: %.1f %.1f %.1f %.1f\n", rss_q[0] / 1024.0,
              rss_q[1] / 1024.0, rss_q[2] / 1024.0, rss_q[3] / 1024.0);
  std::fflush(stdout);
  // Flat: the last quarter no worse than the second (past the start-up) beyond what a shared machine's
  // scheduling explains; memory bounded by the comparison's windows, not the run.
  EXPECT_LT(percentile(quarter[3], 0.5), 100.0) << "the service falls behind the frames";
  EXPECT_LT(p99[3], 2 * p99[1] + 50) << "latency grows over the run";
  EXPECT_LT(rss_q[3], rss_q[1] + 32 * 1024) << "memory grows over the run";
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
  st.config.station.reference.total_timeout_s = 30;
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

}  // namespace
}  // namespace moura
