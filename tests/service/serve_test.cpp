// `moura serve` as a station runs it, with real parts: the real binary, a real HTTP server on
// 127.0.0.1 serving IAGA-2002 of the synthetic field (and misbehaving), real DDS participants in the
// test (loopback, a domain of the test's own), a real SQLite file. The simulator is sped up so that
// hours of a station's life pass in seconds.
#include <gtest/gtest.h>

#include <signal.h>
#include <algorithm>

#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "fusion/kindex.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/checkpoint.hpp"
#include "service/serve_support.hpp"
#include "service/service.hpp"

namespace moura {
namespace {

using namespace test;  // the fixtures of serve_support.hpp

TEST(Serve, BadConfigIsOneLineAndExitTwo) {
  TempDir dir;
  const std::string shipped = test::read_all(std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml");
  const auto lines = std::count(shipped.begin(), shipped.end(), '\n');
  test::write_all(dir / "bad.toml", shipped + "[store]\ncheckpoint_s = 5\n");
  const auto r = test::run_moura("serve --config '" + (dir / "bad.toml").string() + "'", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.toml:" + std::to_string(lines + 2)), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("checkpoint_s"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

// Frames become CalibratedSamples on DDS carrying the field the simulator was given; Health comes
// with them; the reference's minutes are fetched and published; SIGTERM stops cleanly.
TEST(Serve, SamplesArriveOnDdsWithTheField) {
  TempDir dir;
  const double speed = 60;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.write();
  auto p = participant();
  std::string error;
  dds::Reader samples(*p, *dds::find_topic("CalibratedSample"), error);
  dds::Reader health(*p, *dds::find_topic("Health"), error);
  dds::Reader reference(*p, *dds::find_topic("ReferenceMinute"), error);
  ASSERT_TRUE(samples.ok() && health.ok() && reference.ok()) << error;

  ref.restart_clock(kStart);
  const auto host_ns = [] {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
  };
  const std::int64_t started = host_ns();
  Background serve(st.serve_args(), dir / "out", dir / "err");
  std::set<std::string> stations;
  const auto got = take<moura_CalibratedSample, moura_CalibratedSample>(
      samples, 30,
      [&](const moura_CalibratedSample& s) {
        stations.insert(s.station);
        moura_CalibratedSample c = s;
        c.station = nullptr;
        return c;
      },
      120);
  const std::int64_t taken = host_ns();
  ASSERT_GE(got.size(), 120u) << test::read_all(dir / "err");
  EXPECT_EQ(stations, std::set<std::string>{"TEST-1"});
  double worst = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const moura_CalibratedSample& s = got[i];
    // When the service took the frame's line: on the host's clock, within the test's span.
    EXPECT_GE(s.received_ns, started);
    EXPECT_LE(s.received_ns, taken);
    if (i > 0) {
      EXPECT_GT(s.time_ns, got[i - 1].time_ns);
      EXPECT_GE(s.received_ns, got[i - 1].received_ns);
    }
    const Vector3 truth = synthetic_field(st.config.simulator.field, s.time_ns);
    for (std::size_t k = 0; k < 3; ++k) {
      if (!std::isfinite(s.b1[k])) continue;  // an axis suppressed as a transmission error
      worst = std::max(worst, std::abs(s.b1[k] - truth[k]));
    }
    if (std::isfinite(s.h1)) {
      EXPECT_NEAR(s.h1, std::hypot(s.b1[0], s.b1[1]), 1e-6);
    }
  }
  // The instrument noise (Table 2, 0.85 nT/√Hz), the quantisation and the accelerometer's tilt noise.
  EXPECT_LT(worst, 25.0) << "the calibrated field is off the truth";
  const auto h = take<moura_Health, std::string>(
      health, 15, [](const moura_Health& x) { return std::string(x.store_state); }, 1);
  ASSERT_FALSE(h.empty());
  EXPECT_EQ(h.back(), "ok");
  std::set<std::string> data_types;
  const auto refs = take<moura_ReferenceMinute, moura_ReferenceMinute>(
      reference, 20,
      [&](const moura_ReferenceMinute& x) {
        data_types.insert(x.data_type ? x.data_type : "(null)");
        moura_ReferenceMinute c = x;
        c.observatory = c.data_type = nullptr;
        return c;
      },
      10);
  ASSERT_GE(refs.size(), 10u) << test::read_all(dir / "err");
  // The publication state of the day the minute came in (the server's files say variation).
  EXPECT_EQ(data_types, std::set<std::string>{"variation"});
  const Vector3 b = synthetic_field(st.config.simulator.field, refs[0].time_ns);
  EXPECT_NEAR(refs[0].x, b[0], 0.01);
  EXPECT_NEAR(refs[0].z, b[2], 0.01);

  ::kill(serve.pid(), SIGTERM);
  EXPECT_EQ(serve.wait(15), 0) << test::read_all(dir / "err");
  const std::string log = test::read_all(dir / "err");
  EXPECT_NE(log.find("SIGTERM: stopping"), std::string::npos) << log;
  auto store = open_store(st.db);
  EXPECT_TRUE(store->state("checkpoint.meta").has_value());
  EXPECT_GT(store->minutes("TEST-1", kStart, kStart + kNsPerDay).size(), 0u);
}

// kill -9 in the middle of a run, then a restart: every minute from the first to the last is stored
// once, fetching resumes (a complete day is not fetched again), and the recorded frames replayed
// through `moura compare` give the estimates the live service stored.
TEST(Serve, KillNineAndRestartLosesNothingAndMatchesTheReplay) {
  TempDir dir;
  const double speed = 3600;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.write();

  ref.restart_clock(kStart);
  {
    Background serve(st.serve_args(), dir / "out1", dir / "err1");
    ASSERT_TRUE(wait_for(30, [&] {
      const auto last = last_minute(st.db, true);
      return last && *last > kStart + 3 * 3600 * kNsPerSecond;
    })) << test::read_all(dir / "err1");
    ::kill(serve.pid(), SIGKILL);
    serve.wait(10);
  }
  // Where the instrument was when the service died: the journal's last frame.
  TimeNs killed_at = 0;
  for (const auto& e : std::filesystem::directory_iterator(st.raw)) {
    std::istringstream in(test::read_all(e.path()));
    for (std::string line; std::getline(in, line);)
      if (auto t = parse_iso8601(line.substr(0, line.find(',')))) killed_at = std::max(killed_at, *t);
  }
  ASSERT_GT(killed_at, kStart + 3 * 3600 * kNsPerSecond);
  // The restart: its simulator goes on after the last frame received, so the reference server's
  // clock is set there too.
  ref.restart_clock(killed_at);
  int asked_before_restart = 0;
  for (const std::string& r : ref.requests())
    if (r.find("dataStartDate=2013-02-20") != std::string::npos) ++asked_before_restart;
  ASSERT_GE(asked_before_restart, 1);
  {
    auto s = open_store(st.db);
    const auto days = s->fetch_days("SPT");
    ASSERT_FALSE(days.empty());
    EXPECT_EQ(days.front().minutes, 1440) << "the first run completed the day before its start";
  }
  {
    Background serve(st.serve_args(), dir / "out2", dir / "err2");
    ASSERT_TRUE(wait_for(30, [&] {
      const auto last = last_minute(st.db);
      return last && *last > killed_at + 3 * 3600 * kNsPerSecond;
    })) << test::read_all(dir / "err2");
    // Let the reference catch up with the last minutes before stopping.
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    ::kill(serve.pid(), SIGTERM);
    ASSERT_EQ(serve.wait(20), 0) << test::read_all(dir / "err2");
    const std::string log = test::read_all(dir / "err2");
    EXPECT_NE(log.find("checkpoint: restored"), std::string::npos) << log;
  }

  auto s = open_store(st.db);
  const auto minutes = s->minutes("TEST-1", kStart - kNsPerDay, kStart + 10 * kNsPerDay);
  ASSERT_GT(minutes.size(), 6u * 60);
  for (std::size_t i = 1; i < minutes.size(); ++i)
    ASSERT_EQ(minutes[i].time - minutes[i - 1].time, 60 * kNsPerSecond)
        << "a minute is missing after " << format_iso8601(minutes[i - 1].time) << "\nfirst run:\n"
        << test::read_all(dir / "err1") << "\nsecond run:\n"
        << test::read_all(dir / "err2");
  // The day before the start was completed by the first run: the second never asks for it again.
  int asked_after = 0;
  for (const std::string& r : ref.requests())
    if (r.find("dataStartDate=2013-02-20") != std::string::npos) ++asked_after;
  EXPECT_EQ(asked_after, asked_before_restart);

  // The replay: the raw journal (what the instrument sent, across the kill) through `moura compare`.
  std::string raw;
  for (const auto& e : std::filesystem::directory_iterator(st.raw)) {
    const std::string text = test::read_all(e.path());
    raw += raw.empty() ? text : text.substr(text.find('\n') + 1);
  }
  test::write_all(dir / "replay.csv", raw);
  const TimeNs last = minutes.back().time;
  test::write_all(dir / "ref.min", synthetic_iaga(st.config.simulator.field, "SPT", kStart / kNsPerDay, 1,
                                                  last + 3600 * kNsPerSecond));
  const auto r = test::run_moura(
      "compare --config '" + st.config_path.string() + "' --raw '" + (dir / "replay.csv").string() +
          "' --reference '" + (dir / "ref.min").string() + "' --out '" + (dir / "replay.json").string() + "'",
      dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::read_all(dir / "replay.json"));
  ASSERT_TRUE(j.contains("estimates")) << "moura compare lists its estimates";
  std::map<std::pair<std::string, std::string>, nlohmann::json> replay;
  for (const auto& e : j["estimates"])
    replay[{e["axis"].get<std::string>(), e["time"].get<std::string>()}] = e;
  const auto stored = s->estimates("TEST-1", kStart, last + kNsPerDay);
  ASSERT_GE(stored.size(), 6u * 5);
  std::size_t checked = 0, eq22 = 0;
  for (const EstimateRow& e : stored) {
    const auto it = replay.find({e.axis, format_iso8601(e.time)});
    ASSERT_NE(it, replay.end()) << e.axis << " " << format_iso8601(e.time) << " is not in the replay";
    const nlohmann::json& x = it->second;
    EXPECT_EQ(x["n"].get<std::int64_t>(), e.n) << e.axis << " " << format_iso8601(e.time);
    EXPECT_EQ(x["status"].get<std::string>(), e.status);
    if (std::isfinite(e.eq22_ppm_per_c)) {
      ++eq22;
      // compare's JSON gives ppm/°C to 0.1.
      EXPECT_NEAR(x["eq22_ppm_per_c"].get<double>(), e.eq22_ppm_per_c, 0.0501)
          << e.axis << " " << format_iso8601(e.time);
    } else {
      EXPECT_TRUE(x["eq22_ppm_per_c"].is_null());
    }
    if (std::isfinite(e.per_c)) {
      EXPECT_NEAR(x["per_c"].get<double>(), e.per_c, 1e-9) << e.axis << " " << format_iso8601(e.time);
    }
    ++checked;
  }
  EXPECT_EQ(checked, stored.size());
  EXPECT_GT(eq22, stored.size() / 2) << "Eq. 22 was compared on most estimates";
}

// The reference server fails in the ways real ones do — 500, an HTML page with status 200, a body
// cut short, a stall — and then works: the service goes on publishing samples throughout, says what
// is wrong on Health, logs every attempt, and in the end stores the reference's minutes.
TEST(Serve, MisbehavingReferenceServerIsSurvived) {
  TempDir dir;
  const double speed = 120;
  Station st(dir, speed, "");
  ReferenceServer ref(st.config.simulator.field, speed);
  std::atomic<int> n{0};
  ref.fault = [&](const std::string&) {
    const int k = ++n;
    if (k <= 2) return HttpReply{500, "text/plain", "internal error"};
    if (k <= 4)
      return HttpReply{200, "text/html", "<!DOCTYPE html><html><body>Service unavailable</body></html>"};
    if (k == 5) {
      HttpReply r{200, "text/plain", std::string(4000, 'x')};
      r.mode = HttpReply::Mode::truncate;
      return r;
    }
    if (k == 6) {
      HttpReply r{200, "text/plain", std::string(4000, 'x')};
      r.mode = HttpReply::Mode::stall;
      r.stall_ms = 3000;
      return r;
    }
    return HttpReply{0, "", ""};  // the real answer
  };
  st.config.station.reference.base_url = ref.base_url();
  st.config.station.reference.poll_s = 120;  // one poll a wall second
  st.config.station.health_interval_s = 0.5;
  st.write();
  auto p = participant();
  std::string error;
  dds::Reader samples(*p, *dds::find_topic("CalibratedSample"), error);
  dds::Reader health(*p, *dds::find_topic("Health"), error);
  ASSERT_TRUE(samples.ok() && health.ok()) << error;

  ref.restart_clock(kStart);
  Background serve(st.serve_args(), dir / "out", dir / "err");
  // While the reference fails, samples keep coming and Health names the reference's trouble.
  std::string detail;
  const auto got = take<moura_Health, std::string>(
      health, 15,
      [&](const moura_Health& h) {
        if (std::string(h.detail).find("reference") != std::string::npos) detail = h.detail;
        return std::string(h.detail);
      },
      8);
  EXPECT_FALSE(detail.empty()) << "Health never told of the failing reference";
  const auto s = take<moura_CalibratedSample, TimeNs>(
      samples, 10, [](const moura_CalibratedSample& x) { return x.time_ns; }, 50);
  EXPECT_GE(s.size(), 50u);
  ASSERT_TRUE(wait_for(40, [&] {
    if (!std::filesystem::exists(st.db)) return false;
    std::string e;
    auto db = Store::open(st.db.string(), e, true);
    return db && db->reference_minutes("SPT", kStart, kStart + kNsPerDay).size() >= 30;
  })) << test::read_all(dir / "err");
  ::kill(serve.pid(), SIGTERM);
  EXPECT_EQ(serve.wait(20), 0) << test::read_all(dir / "err");

  auto db = open_store(st.db);
  const auto log = db->fetch_log(0, INT64_MAX);
  std::string outcomes;
  for (const FetchLogRow& r : log)
    outcomes += r.outcome + "\n";
  EXPECT_NE(outcomes.find("500"), std::string::npos) << outcomes;
  EXPECT_NE(outcomes.find("HTML"), std::string::npos) << outcomes;
  EXPECT_NE(outcomes.find("stall"), std::string::npos) << outcomes;
  EXPECT_NE(outcomes.find("ok"), std::string::npos) << outcomes;
  // What was stored is the reference's field, not a page or a truncated body.
  for (const ReferenceRow& r : db->reference_minutes("SPT", kStart, kStart + kNsPerDay)) {
    const Vector3 b = synthetic_field(st.config.simulator.field, r.time);
    ASSERT_NEAR(r.x, b[0], 0.01);
    ASSERT_NEAR(r.y, b[1], 0.01);
  }
}

// SIGHUP with a bad file, and a good one: Fault.BadConfigOnReloadKeepsTheOldOne (fault_test.cpp).

// A monitor that joins late gets the latest estimate of every axis and the storm state at once
// (transient-local, keep-last 1 per key), equal to what the service stored.
TEST(Serve, LateJoinerGetsTheLatestEstimatesAndStormState) {
  TempDir dir;
  const double speed = 7200;
  Station st(dir, speed, "");
  // A day and more of quiet field first: the detectors learn their baselines from it.
  st.config.simulator.field.storm = true;
  st.config.simulator.field.storm_onset = kStart + 30 * 3600 * kNsPerSecond;
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.write();
  ref.restart_clock(kStart);
  Background serve(st.serve_args(), dir / "out", dir / "err");
  ASSERT_TRUE(wait_for(45, [&] {
    if (!std::filesystem::exists(st.db)) return false;
    std::string e;
    auto db = Store::open(st.db.string(), e, true);
    return db && !db->storms("TEST-1", kStart, kStart + 10 * kNsPerDay).empty() &&
           db->estimates("TEST-1", kStart, kStart + 10 * kNsPerDay).size() >= 12;
  })) << test::read_all(dir / "err");

  auto p = participant();
  std::string error;
  dds::Reader estimates(*p, *dds::find_topic("OffsetDriftEstimate"), error);
  dds::Reader storms(*p, *dds::find_topic("StormEvent"), error);
  dds::Reader reports(*p, *dds::find_topic("ReportAnnouncement"), error);
  ASSERT_TRUE(estimates.ok() && storms.ok() && reports.ok()) << error;
  struct Est {
    std::string axis;
    TimeNs time;
    std::uint32_t n;
    double eq22;
  };
  std::map<std::string, Est> latest;
  const auto got = take<moura_OffsetDriftEstimate, Est>(
      estimates, 5,
      [&](const moura_OffsetDriftEstimate& e) {
        Est x{e.axis, e.time_ns, e.n, e.eq22_ppm_per_c};
        if (!latest.count(x.axis) || latest[x.axis].time < x.time) latest[x.axis] = x;
        return x;
      },
      6);
  ASSERT_EQ(latest.size(), 6u) << "every axis' estimate reaches the late joiner";
  struct Storm {
    std::string source, storm_class;
    TimeNs onset;
    double delta_h_nt, delta_h_scaled_nt;
  };
  const auto st_got = take<moura_StormEvent, Storm>(
      storms, 5,
      [](const moura_StormEvent& e) {
        return Storm{e.source, e.storm_class, e.onset_ns, e.delta_h_nt, e.delta_h_scaled_nt};
      },
      1);
  ASSERT_FALSE(st_got.empty()) << "the storm state reaches the late joiner";
  for (const Storm& s : st_got) {  // the observed ΔH, and the Dst-equivalent one (× 1/cos λ ≥ 1) beside it
    EXPECT_LT(s.delta_h_scaled_nt, -30) << s.source;
    EXPECT_LE(s.delta_h_scaled_nt, s.delta_h_nt) << s.source;
    EXPECT_LT(s.delta_h_nt, 0) << s.source;
  }
  // The nightly report of the first day was written at 00:30 of the next (simulated) and announced.
  const auto announced = take<moura_ReportAnnouncement, std::pair<std::string, std::string>>(
      reports, 5,
      [](const moura_ReportAnnouncement& a) {
        return std::make_pair(std::string(a.date), std::string(a.path));
      },
      1);
  ASSERT_FALSE(announced.empty()) << "no ReportAnnouncement reached the late joiner";
  EXPECT_GE(announced.back().first, "2013-02-21");
  EXPECT_TRUE(std::filesystem::exists(announced.back().second)) << announced.back().second;
  const auto report = nlohmann::json::parse(
      test::read_all(std::filesystem::path(announced.back().second).parent_path() / "report.json"));
  EXPECT_EQ(report["station"], "TEST-1") << report.dump().substr(0, 400);
  {  // and beside it the day's IAGA-2002 file of the station ([export], on by default: docs/export.md)
    std::string date = announced.back().first;
    date.erase(std::remove(date.begin(), date.end(), '-'), date.end());
    const auto iaga_file =
        std::filesystem::path(announced.back().second).parent_path() / ("mou" + date + "vmin.min");
    const std::string text = test::read_all(iaga_file);
    EXPECT_NE(text.find(" IAGA Code              MOU"), std::string::npos) << iaga_file;
    EXPECT_NE(text.find(announced.back().first + " 23:59:00.000"), std::string::npos) << iaga_file;
  }
  ::kill(serve.pid(), SIGTERM);
  ASSERT_EQ(serve.wait(20), 0) << test::read_all(dir / "err");

  auto db = open_store(st.db);
  for (const auto& [axis, e] : latest) {
    bool found = false;
    for (const EstimateRow& r : db->estimates("TEST-1", e.time, e.time + 1))
      if (r.axis == axis) {
        found = true;
        EXPECT_EQ(static_cast<std::int64_t>(e.n), r.n) << axis;
        if (std::isfinite(r.eq22_ppm_per_c)) {
          EXPECT_DOUBLE_EQ(e.eq22, r.eq22_ppm_per_c) << axis;
        }
      }
    EXPECT_TRUE(found) << axis << " at " << format_iso8601(e.time) << " is not stored";
  }
  for (const Storm& s : st_got) {
    EXPECT_FALSE(s.storm_class.empty());
    EXPECT_LT(std::abs(s.onset - st.config.simulator.field.storm_onset), 3 * 3600 * kNsPerSecond)
        << s.source << " onset " << format_iso8601(s.onset);
  }
}

// The live K index (issue 14, docs/activity.md "Live"): with [activity] k9_nt and longitude_deg the service
// publishes each stream's final K at its interval's end and the running interval's provisional K; a late
// joiner gets the latest final and the provisional of each source (transient-local, keep-last 1 per key:
// station, source, provisional), and so does `moura monitor`; the store holds the same finals, one row per
// interval; the nightly report has the day's K, its sum and Ak.
TEST(Serve, TheKIndexGoesLiveToDdsTheStoreAndTheReport) {
  TempDir dir;
  const double speed = 7200;
  Station st(dir, speed, "");
  st.config.station.activity.k9_nt = 500;
  st.config.station.activity.longitude_deg = 355.65;
  st.config.station.activity.reference_k9_nt = 450;
  ReferenceServer ref(st.config.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.write();
  ref.restart_clock(kStart);
  Background serve(st.serve_args(), dir / "out", dir / "err");
  const TimeNs day2 = kStart + kNsPerDay;
  const auto finals_of = [](const std::vector<KIndexRow>& rows, const std::string& source) {
    std::vector<KIndexRow> out;
    for (const KIndexRow& r : rows)
      if (r.source == source && !r.provisional) out.push_back(r);
    return out;
  };
  ASSERT_TRUE(wait_for(60, [&] {
    if (!std::filesystem::exists(st.db)) return false;
    std::string e;
    auto db = Store::open(st.db.string(), e, true);
    if (!db) return false;
    const auto k = db->kindex("TEST-1", kStart, kStart + 10 * kNsPerDay);
    return finals_of(k, "sensor1").size() >= 9 && finals_of(k, "SPT").size() >= 4 &&
           std::filesystem::exists(std::filesystem::path(st.config.station.report.dir) / "2013-02-21" /
                                   "report.json");
  })) << test::read_all(dir / "err");

  auto p = participant();
  std::string error;
  dds::Reader reader(*p, *dds::find_topic("KIndexSample"), error);
  ASSERT_TRUE(reader.ok()) << error;
  struct K {
    std::string source;
    bool provisional;
    TimeNs start;
    int k, minutes;
    double range_nt, k9_nt;
    int ak, g;
  };
  std::map<std::pair<std::string, bool>, K> latest;
  take<moura_KIndexSample, K>(
      reader, 5,
      [&](const moura_KIndexSample& x) {
        K k{x.source, x.provisional, x.start_ns, x.k, x.minutes, x.range_nt, x.k9_nt, x.ak, x.g};
        latest[{k.source, k.provisional}] = k;
        return k;
      },
      6);
  for (const char* source : {"sensor1", "sensor2", "SPT"}) {
    ASSERT_TRUE(latest.count({source, false})) << source << ": no final reached the late joiner";
    ASSERT_TRUE(latest.count({source, true})) << source << ": no provisional reached the late joiner";
    const K& f = latest[{source, false}];
    const K& pr = latest[{source, true}];
    std::printf("%s: final %s K%d (%.1f nT, %d min), provisional %s K%d (%d min)\n", source,
                format_iso8601(f.start).c_str(), f.k, f.range_nt, f.minutes, format_iso8601(pr.start).c_str(),
                pr.k, pr.minutes);
    EXPECT_EQ(f.k9_nt, std::string(source) == "SPT" ? 450.0 : 500.0) << source;
    EXPECT_EQ(f.start % kKIntervalNs, 0) << source;
    EXPECT_GT(pr.start, f.start) << source << ": the provisional is of the running interval";
    EXPECT_LE(pr.minutes, 180) << source;
    EXPECT_EQ(f.ak, ak_from_k(f.k));
    EXPECT_EQ(f.g, g_scale(f.k));
  }
  {  // `moura monitor` joining late prints them too: a final and a provisional of each source. For a
     // while, not a count of 6: the service goes on publishing provisionals, so a new one of a source
     // can come before the late-joiner sample of another.
    const auto m = test::run_moura(
        "monitor --domain " + std::to_string(test_domain_id()) + " --topic KIndexSample --json --duration 8",
        dir);
    EXPECT_EQ(m.exit_code, 0) << m.err;
    std::set<std::pair<std::string, bool>> printed;
    std::istringstream lines(m.out);
    for (std::string line; std::getline(lines, line);) {
      const auto j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.contains("provisional")) continue;
      EXPECT_EQ(j["topic"], "KIndexSample") << line;
      EXPECT_TRUE(j["k"].is_number_integer()) << line;
      printed.insert({j["source"].get<std::string>(), j["provisional"].get<bool>()});
    }
    EXPECT_EQ(printed.size(), 6u) << m.out;
  }
  ::kill(serve.pid(), SIGTERM);
  ASSERT_EQ(serve.wait(20), 0) << test::read_all(dir / "err");

  auto db = open_store(st.db);
  const auto rows = db->kindex("TEST-1", kStart, kStart + 10 * kNsPerDay);
  for (const char* source : {"sensor1", "sensor2", "SPT"}) {
    const K& f = latest[{source, false}];
    bool found = false;
    for (const KIndexRow& r : rows)
      if (r.source == source && r.start == f.start) {
        found = true;
        EXPECT_FALSE(r.provisional) << source << ": a final replaces its provisional row";
        EXPECT_EQ(r.k, f.k) << source;
        EXPECT_EQ(r.range_nt, f.range_nt) << source;
        EXPECT_EQ(r.minutes, f.minutes) << source;
      }
    EXPECT_TRUE(found) << source << " " << format_iso8601(f.start) << " is not stored";
    // Every interval from the first on, once, in order; only the last one stored may be provisional.
    std::vector<KIndexRow> mine;
    for (const KIndexRow& r : rows)
      if (r.source == source) mine.push_back(r);
    ASSERT_FALSE(mine.empty()) << source;
    for (std::size_t i = 0; i + 1 < mine.size(); ++i) {
      EXPECT_FALSE(mine[i].provisional) << source << " " << i;
      EXPECT_EQ(mine[i + 1].start - mine[i].start, kKIntervalNs) << source << " " << i;
    }
  }
  // The first day's eight sensor-1 K in the store are final, full and quiet-to-unsettled (a quiet field).
  const auto day1 = finals_of(db->kindex("TEST-1", kStart, day2), "sensor1");
  ASSERT_EQ(day1.size(), 8u);
  // The nightly report of the first day: the K of each source, the sum and Ak of sensor 1's eight finals.
  const auto report = nlohmann::json::parse(
      test::read_all(std::filesystem::path(st.config.station.report.dir) / "2013-02-21" / "report.json"));
  ASSERT_TRUE(report.contains("kindex")) << report.dump().substr(0, 400);
  bool have_sensor1 = false;
  for (const auto& s : report["kindex"]) {
    if (s["source"] != "sensor1") continue;
    have_sensor1 = true;
    ASSERT_EQ(s["k"].size(), 8u);
    int sum = 0;
    double ak = 0;
    for (std::size_t i = 0; i < 8; ++i) {
      EXPECT_EQ(s["k"][i], day1[i].k) << i;
      EXPECT_EQ(s["provisional"][i], false) << i;
      sum += day1[i].k;
      ak += ak_from_k(day1[i].k) / 8.0;
    }
    std::printf("report 2013-02-21 sensor1: K %s, sum %s, Ak %s\n", s["k"].dump().c_str(),
                s["sum"].dump().c_str(), s["ak"].dump().c_str());
    EXPECT_EQ(s["sum"], sum);
    EXPECT_NEAR(s["ak"].get<double>(), ak, 0.05);
    EXPECT_EQ(s["k9_nt"], 500.0);
  }
  EXPECT_TRUE(have_sensor1) << report["kindex"].dump();
  const std::string csv =
      test::read_all(std::filesystem::path(st.config.station.report.dir) / "2013-02-21" / "kindex.csv");
  EXPECT_EQ(csv.rfind("source,start,k,range_nt,provisional,minutes,k9_nt,ak,g\n", 0), 0u) << csv;
  EXPECT_NE(csv.find("sensor1,2013-02-21T21:00:00Z,"), std::string::npos) << csv;
}

// The joint fit's estimates reach a late joiner with their σs. The fit needs 3 days of minutes, which the
// service at a test's speed would take minutes of wall time to make: the station's checkpoint is made in
// the test instead, by the very Comparison the service runs (its outputs, configuration and fingerprint),
// fed 3 days and 4 hours of the simulator's frames and the reference's minutes in-process (≈ 1 s). The
// service restores it and goes on; at the next drift-block end it publishes a RotationEstimate per sensor
// and an OffsetDriftEstimate per axis from the joint fit. A monitor that joins after that gets the latest
// of each (transient-local, keep-last 1 per key), equal to what the store holds.
TEST(Serve, TheJointFitsEstimatesReachALateJoinerWithTheirSigmas) {
  TempDir dir;
  const double speed = 1800;
  Station st(dir, speed, "");
  const Config& cfg = st.config;
  constexpr TimeNs kHourNs = 3600 * kNsPerSecond;
  const TimeNs seeded_until = kStart + (3 * 24 + 4) * kHourNs;
  TimeNs last_frame = 0;
  {
    const ComparisonOutputs outputs{.samples = true,
                                    .minutes = true,
                                    .comparisons = true,
                                    .offset_drift = true,
                                    .storms = true,
                                    .joint_fit = true,
                                    .joint_fit_estimates = true};
    Comparison c(cfg.instrument, cfg.comparison, cfg.station.reference.observatory, outputs);
    Simulator sim(cfg.instrument, cfg.simulator);
    const auto step = static_cast<TimeNs>(std::llround(1e9 / cfg.simulator.rate_hz));
    StreamPosition at;
    TimeNs next_reference = kStart;
    const auto round2 = [](double v) { return std::round(v * 100) / 100; };
    for (TimeNs t = kStart; t < seeded_until; t += step) {
      const SimulatedFrame f = sim.next(t, synthetic_field(cfg.simulator.field, t));
      if (f.crc_damaged) {
        c.reject_line(true);
      } else if (!f.lost) {
        c.push_frame(f.frame);
        at.last_frame_time = f.frame.time;
        at.last_seq = f.frame.seq;
      }
      for (; next_reference + 2 * kNsPerMinute <= t; next_reference += kNsPerMinute) {
        const Vector3 b = synthetic_field(cfg.simulator.field, next_reference);
        const double x = round2(b[0]), y = round2(b[1]), z = round2(b[2]);
        c.push_reference(next_reference, x, y, z, round2(std::sqrt(x * x + y * y + z * z)));
      }
      while (c.pop_sample() || c.pop_minute() || c.pop_comparison() || c.pop_offset_drift() ||
             c.pop_storm() || c.pop_joint_fit()) {
      }
    }
    last_frame = at.last_frame_time;
    at.have_frame = true;
    at.last_day = floor_div(at.last_frame_time, kNsPerDay);
    at.checkpoint_key =
        floor_div(at.last_frame_time, static_cast<TimeNs>(cfg.station.store.checkpoint_s * 1e9));
    Checkpoints checkpoints(cfg.station.name, state_fingerprint(cfg));
    std::string error;
    auto store = Store::open(st.db.string(), error);
    ASSERT_TRUE(store) << error;
    StoreWriter::CheckpointWork work = checkpoints.take(c, at, RawJournal::Position{}, at.last_frame_time);
    ASSERT_EQ(store->begin(), SQLITE_OK);
    if (work.increments) {
      ASSERT_EQ(work.increments(*store), SQLITE_OK);
    }
    ASSERT_EQ(work.state(*store), SQLITE_OK);
    ASSERT_EQ(store->commit(), SQLITE_OK);
  }
  ReferenceServer ref(cfg.simulator.field, speed);
  st.config.station.reference.base_url = ref.base_url();
  st.write();
  ref.restart_clock(last_frame);
  Background serve(st.serve_args(), dir / "out", dir / "err");
  ASSERT_TRUE(wait_for(60, [&] {
    std::string e;
    auto db = Store::open(st.db.string(), e, true);
    return db && db->rotations("TEST-1", last_frame, last_frame + 10 * kNsPerDay).size() >= 2;
  })) << test::read_all(dir / "err");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  auto p = participant();
  std::string error;
  dds::Reader rotations(*p, *dds::find_topic("RotationEstimate"), error);
  dds::Reader estimates(*p, *dds::find_topic("OffsetDriftEstimate"), error);
  ASSERT_TRUE(rotations.ok() && estimates.ok()) << error;
  struct Rot {
    std::string sensor;
    TimeNs time;
    bool valid;
    std::array<double, 3> sigma;
    double total, tau_sigma, clock_sigma;
    std::array<double, 9> matrix;
  };
  std::map<std::string, Rot> latest_rotation;
  take<moura_RotationEstimate, int>(
      rotations, 10,
      [&](const moura_RotationEstimate& r) {
        Rot x{r.sensor,
              r.time_ns,
              r.valid,
              {r.angle_sigma_deg[0], r.angle_sigma_deg[1], r.angle_sigma_deg[2]},
              r.sigma_total_deg,
              r.tau_sigma_s,
              r.clock_offset_sigma_s,
              {}};
        std::copy(std::begin(r.matrix), std::end(r.matrix), x.matrix.begin());
        if (!latest_rotation.count(x.sensor) || latest_rotation[x.sensor].time < x.time)
          latest_rotation[x.sensor] = x;
        return 0;
      },
      2);
  ASSERT_EQ(latest_rotation.size(), 2u) << "both sensors' rotation estimates reach the late joiner\n"
                                        << test::read_all(dir / "err");
  struct Est {
    TimeNs time;
    std::string source, verdict;
    double sigma, statistical, systematic, new_per_c;
  };
  std::map<std::string, Est> latest;
  take<moura_OffsetDriftEstimate, int>(
      estimates, 10,
      [&](const moura_OffsetDriftEstimate& e) {
        Est x{e.time_ns,
              e.source,
              e.verdict,
              e.sigma_per_c,
              e.sigma_statistical_per_c,
              e.sigma_systematic_per_c,
              e.new_per_c};
        if (!latest.count(e.axis) || latest[e.axis].time < x.time) latest[e.axis] = x;
        return 0;
      },
      6);
  ASSERT_EQ(latest.size(), 6u);
  ::kill(serve.pid(), SIGTERM);
  ASSERT_EQ(serve.wait(20), 0) << test::read_all(dir / "err");
  const std::string log = test::read_all(dir / "err");
  EXPECT_NE(log.find("checkpoint: restored"), std::string::npos) << log;

  for (const auto& [sensor, r] : latest_rotation) {
    ASSERT_TRUE(r.valid) << sensor;
    for (double s : r.sigma)
      EXPECT_TRUE(std::isfinite(s) && s > 0) << sensor;
    EXPECT_NEAR(r.total,
                std::sqrt(r.sigma[0] * r.sigma[0] + r.sigma[1] * r.sigma[1] + r.sigma[2] * r.sigma[2]),
                1e-9 * r.total);
    EXPECT_TRUE(std::isfinite(r.tau_sigma) && std::isfinite(r.clock_sigma)) << sensor;
    // A rotation: orthonormal rows.
    Eigen::Matrix3d m;
    for (int i = 0; i < 9; ++i)
      m(i / 3, i % 3) = r.matrix[static_cast<std::size_t>(i)];
    EXPECT_LT((m * m.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-9) << sensor;
  }
  auto db = open_store(st.db);
  for (const auto& [axis, e] : latest) {
    EXPECT_EQ(e.source, "joint_fit") << axis;
    EXPECT_TRUE(std::isfinite(e.sigma) && e.sigma > 0) << axis;
    EXPECT_NEAR(e.sigma, std::hypot(e.statistical, e.systematic), 1e-9 * e.sigma) << axis;
    EXPECT_FALSE(e.verdict.empty()) << axis;
    bool found = false;
    for (const EstimateRow& r : db->estimates("TEST-1", e.time, e.time + 1))
      if (r.axis == axis) {
        found = true;
        EXPECT_EQ(r.sigma_per_c, e.sigma) << axis;
        EXPECT_EQ(r.new_per_c, e.new_per_c) << axis;
        EXPECT_EQ(r.verdict, e.verdict) << axis;
      }
    EXPECT_TRUE(found) << axis << " at " << format_iso8601(e.time) << " is not stored";
  }
  for (const auto& [sensor, r] : latest_rotation) {
    const auto rows = db->rotations("TEST-1", r.time, r.time + 1);
    ASSERT_FALSE(rows.empty()) << sensor;
    bool found = false;
    for (const RotationRow& row : rows)
      if (row.sensor == sensor) {
        found = true;
        EXPECT_EQ(row.sigma_total_deg, r.total) << sensor;
        EXPECT_EQ(row.matrix, r.matrix) << sensor;
      }
    EXPECT_TRUE(found) << sensor;
  }
}

}  // namespace
}  // namespace moura
