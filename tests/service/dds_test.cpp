// moura's DDS topics between processes on loopback: a writer in the test, `moura monitor` as the
// subscriber (a real Cyclone DDS participant in another process), and the reverse for late joiners.
#include "service/dds/dds.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>

#include "service/config.hpp"
#include "service/dds/sample_json.hpp"
#include "test_support.hpp"

namespace moura::test {
namespace {

std::vector<nlohmann::json> json_lines(const std::string& s) {
  std::vector<nlohmann::json> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) out.push_back(nlohmann::json::parse(l));
  return out;
}

std::unique_ptr<dds::Participant> participant(int domain) {
  dds::DdsConfig c;
  c.domain_id = domain;
  std::string error;
  auto p = dds::Participant::create(c, error);
  EXPECT_TRUE(p) << error;
  return p;
}

bool wait_for(const std::function<bool()>& cond, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (cond()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return cond();
}

// `moura monitor --topic CalibratedSample --count N` in another process, and a writer in this one
// that it has matched.
struct SampleMonitor {
  TempDir dir;
  const int domain = test_domain_id();
  std::unique_ptr<Background> monitor;
  std::unique_ptr<dds::Participant> p;
  std::unique_ptr<dds::Writer> w;

  void start(int count, bool json) {
    std::vector<std::string> args{"monitor",
                                  "--domain",
                                  std::to_string(domain),
                                  "--topic",
                                  "CalibratedSample",
                                  "--count",
                                  std::to_string(count),
                                  "--duration",
                                  "30"};
    if (json) args.push_back("--json");
    monitor = std::make_unique<Background>(args, dir / "out.txt", dir / "err.txt");
    p = participant(domain);
    ASSERT_TRUE(p);
    std::string error;
    w = std::make_unique<dds::Writer>(*p, *dds::find_topic("CalibratedSample"), error);
    ASSERT_TRUE(w->ok()) << error;
    ASSERT_TRUE(wait_for([&] { return w->matched() > 0; }, 15)) << "the monitor never matched: " << err();
  }
  std::string out() const { return read_all(dir / "out.txt"); }
  std::string err() const { return read_all(dir / "err.txt"); }
};

TEST(Dds, CalibratedSamplesReachAMonitorInAnotherProcessWithTheirValues) {
  SampleMonitor m;
  ASSERT_NO_FATAL_FAILURE(m.start(5, true));
  char station[] = "TEST";
  for (unsigned i = 0; i < 5; ++i) {
    moura_CalibratedSample s{};
    s.station = station;
    s.time_ns = 1'361'404'800'000'000'000LL + static_cast<long long>(i) * 1'000'000'000LL;
    s.seq = i;
    s.b1[0] = 26123.4 + i;
    s.b1[1] = -1089.5;
    s.b1[2] = 34981.25;
    s.b2[0] = NAN;  // a suppressed axis leaves its sensor empty
    s.tmp1 = 5.5;
    s.flags = 0x10u;
    ASSERT_EQ(m.w->write(&s), DDS_RETCODE_OK);
  }
  ASSERT_EQ(m.monitor->wait(20), 0) << m.err();
  const auto got = json_lines(m.out());
  ASSERT_EQ(got.size(), 5u);
  for (unsigned i = 0; i < 5; ++i) {
    EXPECT_EQ(got[i]["station"], "TEST");
    EXPECT_EQ(got[i]["seq"], i);
    EXPECT_DOUBLE_EQ(got[i]["b1"][0].get<double>(), 26123.4 + i);
    EXPECT_DOUBLE_EQ(got[i]["b1"][2].get<double>(), 34981.25);
    EXPECT_TRUE(got[i]["b2"][0].is_null());
    EXPECT_EQ(got[i]["flags"], 16);
  }
  EXPECT_EQ(got[0]["time"], "2013-02-21T00:00:00Z");
}

// The monitor says on stderr where a station's seq skipped, and how many it missed in all.
TEST(Dds, MonitorNamesTheSeqsItDidNotReceive) {
  SampleMonitor m;
  ASSERT_NO_FATAL_FAILURE(m.start(6, false));
  char station[] = "GAPS";
  for (const std::uint32_t seq : {0u, 1u, 2u, 5u, 100u, 0u}) {  // two gaps, then a restart
    moura_CalibratedSample s{};
    s.station = station;
    s.time_ns = 1'361'404'800'000'000'000LL + static_cast<long long>(seq) * 1'000'000'000LL;
    s.seq = seq;
    ASSERT_EQ(m.w->write(&s), DDS_RETCODE_OK);
  }
  ASSERT_EQ(m.monitor->wait(20), 0) << m.err();
  const std::string err = m.err();
  EXPECT_NE(err.find("CalibratedSample GAPS: seq 3 to 4 missing (2)"), std::string::npos) << err;
  EXPECT_NE(err.find("CalibratedSample GAPS: seq 6 to 99 missing (94)"), std::string::npos) << err;
  EXPECT_NE(err.find("CalibratedSample GAPS: seq 0 after 100 (the instrument or the service restarted)"),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("CalibratedSample GAPS: 6 received, 96 missing in 2 gap(s), 1 restart(s)"),
            std::string::npos)
      << err;
}

TEST(Dds, ALateJoinerGetsTheLatestEstimatePerAxis) {
  TempDir dir;
  const int domain = test_domain_id();
  auto p = participant(domain);
  ASSERT_TRUE(p);
  std::string error;
  dds::Writer w(*p, *dds::find_topic("OffsetDriftEstimate"), error);
  ASSERT_TRUE(w.ok()) << error;
  char station[] = "TEST", ok[] = "ok";
  const char* axes[] = {"X1", "Y1", "Z1", "X2", "Y2", "Z2"};
  for (int round = 0; round < 2; ++round) {
    for (int a = 0; a < 6; ++a) {
      moura_OffsetDriftEstimate e{};
      e.station = station;
      e.axis = const_cast<char*>(axes[a]);
      e.time_ns = 1'361'404'800'000'000'000LL + round;
      e.per_c = -0.001 * (a + 1) - round;  // the second round is the latest
      e.status = ok;
      ASSERT_EQ(w.write(&e), DDS_RETCODE_OK);
    }
  }
  // Joins after everything was written.
  Background monitor({"monitor", "--domain", std::to_string(domain), "--topic", "OffsetDriftEstimate",
                      "--count", "6", "--json", "--duration", "30"},
                     dir / "out.txt", dir / "err.txt");
  ASSERT_EQ(monitor.wait(30), 0) << read_all(dir / "err.txt");
  const auto got = json_lines(read_all(dir / "out.txt"));
  ASSERT_EQ(got.size(), 6u);
  std::map<std::string, double> by_axis;
  for (const auto& j : got)
    by_axis[j["axis"].get<std::string>()] = j["per_c"].get<double>();
  ASSERT_EQ(by_axis.size(), 6u);
  EXPECT_DOUBLE_EQ(by_axis["X1"], -0.001 - 1);
  EXPECT_DOUBLE_EQ(by_axis["Z2"], -0.006 - 1);
}

TEST(Dds, MonitorListsParticipantsAndTheirTopics) {
  TempDir dir;
  const int domain = test_domain_id();
  auto p = participant(domain);
  ASSERT_TRUE(p);
  std::string error;
  dds::Writer w(*p, *dds::find_topic("Health"), error);
  ASSERT_TRUE(w.ok()) << error;
  const RunResult r = run_moura("monitor --list --duration 2 --domain " + std::to_string(domain), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("writer  Health"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("moura::Health"), std::string::npos) << r.out;
}

TEST(Dds, MonitorTakesTheDomainFromTheStationConfig) {
  TempDir dir;
  const int domain = test_domain_id();
  write_all(dir / "station.toml",
            read_all(std::filesystem::path(MOURA_SOURCE_DIR) / "config" / "moura-qm.toml") +
                "[dds]\ndomain_id = " + std::to_string(domain) + "\n");
  auto p = participant(domain);
  ASSERT_TRUE(p);
  std::string error;
  dds::Writer w(*p, *dds::find_topic("Health"), error);
  ASSERT_TRUE(w.ok()) << error;
  char station[] = "TEST", ok[] = "ok", none[] = "";
  moura_Health h{};
  h.station = station;
  h.store_state = ok;
  h.detail = none;
  h.uptime_s = 12.5;
  ASSERT_EQ(w.write(&h), DDS_RETCODE_OK);
  const RunResult r = run_moura("monitor --config '" + (dir / "station.toml").string() +
                                    "' --topic Health --count 1 --json --duration 20",
                                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto got = json_lines(r.out);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_DOUBLE_EQ(got[0]["uptime_s"].get<double>(), 12.5);
}

TEST(Dds, MonitorRefusesAnUnknownTopic) {
  TempDir dir;
  const RunResult r =
      run_moura("monitor --topic Nope --count 1 --domain " + std::to_string(test_domain_id()), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("CalibratedSample"), std::string::npos);
}

std::int32_t history_depth(dds_entity_t e) {
  dds_qos_t* q = dds_create_qos();
  dds_history_kind_t kind{};
  std::int32_t depth = -1;
  if (dds_get_qos(e, q) != DDS_RETCODE_OK || !dds_qget_history(q, &kind, &depth) ||
      kind != DDS_HISTORY_KEEP_LAST)
    depth = -1;
  dds_delete_qos(q);
  return depth;
}

// [dds] sample_history_s is seconds of frames at the input's rate, within the floor (the old fixed
// depth) and the ceiling; the writer gets it, and moura's readers keep their own 6000.
TEST(Dds, CalibratedSampleHistoriesAreSizedInSecondsOfFrames) {
  Config c;
  c.station.input.kind = InputKind::simulator;
  c.simulator.rate_hz = 100;
  c.station.dds.sample_history_s = 30;
  EXPECT_EQ(dds::sample_history(c), 3000);
  c.simulator.rate_hz = 1;
  EXPECT_EQ(dds::sample_history(c), dds::kMinSampleHistory) << "never fewer than the old depth";
  c.simulator.rate_hz = 1000;
  c.station.dds.sample_history_s = 3600;
  EXPECT_EQ(dds::sample_history(c), dds::kMaxSampleHistory);
  c.station.input.kind = InputKind::serial;
  c.station.dds.sample_history_s = 60;
  EXPECT_EQ(dds::sample_history(c), 6000) << "the instrument's inputs are sized for 100 Hz";

  auto p = participant(test_domain_id());
  ASSERT_TRUE(p);
  std::string error;
  const dds::TopicSpec& spec = *dds::find_topic("CalibratedSample");
  dds::Writer w(*p, spec, error, 4321);
  dds::Reader r(*p, spec, error);
  dds::Reader deep(*p, spec, error, 50000);
  ASSERT_TRUE(w.ok() && r.ok() && deep.ok()) << error;
  EXPECT_EQ(history_depth(w.handle()), 4321);
  EXPECT_EQ(history_depth(r.handle()), 6000);
  EXPECT_EQ(history_depth(deep.handle()), 50000);
}

TEST(Dds, TheDefaultConfigurationIsLoopbackOnly) {
  // The project's default names the loopback interface and no multicast; nothing else.
  const std::string c = dds::kLoopbackConfig;
  EXPECT_NE(c.find("<NetworkInterface name=\"lo\"/>"), std::string::npos);
  EXPECT_NE(c.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  EXPECT_NE(c.find("<Peer Address=\"127.0.0.1\"/>"), std::string::npos);
  EXPECT_EQ(dds::DdsConfig{}.config, c);
}

}  // namespace
}  // namespace moura::test
