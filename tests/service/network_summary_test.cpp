// `moura network-summary` (docs/network-summary.md) end to end over real SQLite stores written by the
// project's Store: two stores, two stations, read back as Markdown and JSON; the latest estimate and rotation
// of each axis and sensor, every storm and K of each stream; stores that cannot be summarised refused
// with the file named.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "fusion/kindex.hpp"
#include "service/store.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

using nlohmann::json;

constexpr TimeNs kStart = 15757 * kNsPerDay;  // 2013-02-21
constexpr TimeNs kHour = 3600 * kNsPerSecond;

bool stored(int rc) {
  return rc == SQLITE_OK || rc == SQLITE_DONE;
}

std::unique_ptr<Store> open_store(const std::filesystem::path& db) {
  std::string error;
  auto store = Store::open(db.string(), error);
  EXPECT_TRUE(store) << error;
  return store;
}

void put_minute(Store& s, const std::string& station, TimeNs t) {
  MinuteRow m;
  m.station = station;
  m.time = t;
  m.b1 = {26000, -1000, 33000};
  m.b2 = m.b1;
  m.coverage = 1;
  EXPECT_TRUE(stored(s.put_minute(m)));
}

EstimateRow joint_estimate(const std::string& station, const std::string& axis, TimeNs t, double per_c) {
  EstimateRow e;
  e.station = station;
  e.axis = axis;
  e.time = t;
  e.per_c = per_c + 1e-6;
  e.stderr_per_c = 2e-7;
  e.source = "joint_fit";
  e.new_per_c = per_c;
  e.sigma_per_c = 5e-7;
  e.sigma_statistical_per_c = 3e-7;
  e.sigma_systematic_per_c = 4e-7;
  e.n = 1440;
  e.status = "ok";
  e.verdict = "separable";
  return e;
}

KIndexRow k_row(const std::string& station, const std::string& source, TimeNs start, int k,
                bool provisional) {
  KIndexRow r;
  r.station = station;
  r.source = source;
  r.start = start;
  r.k = k;
  r.range_nt = 10.0 * k;
  r.minutes = provisional ? 40 : 180;
  r.provisional = provisional;
  r.k9_nt = 500;
  r.ak = ak_from_k(k);
  r.g = g_scale(k);
  return r;
}

// ALPHA (store a): joint-fit estimates of sensor 1's three axes and sensor 2's X, each axis twice (the
// later one is the one adopted); a valid rotation of sensor 1 (twice) and a refused one of sensor 2; two
// storms of sensor 1 and one of the observatory; K of sensor 1 and of the observatory.
void write_alpha(const std::filesystem::path& db) {
  auto s = open_store(db);
  ASSERT_TRUE(s);
  s->begin();
  for (int i = 0; i < 120; ++i)
    put_minute(*s, "ALPHA", kStart + i * 60 * kNsPerSecond);
  for (const char* axis : {"X1", "Y1", "Z1", "X2"}) {
    EXPECT_TRUE(stored(s->put_estimate(joint_estimate("ALPHA", axis, kStart + kHour, -9e-6))));
    EXPECT_TRUE(stored(s->put_estimate(joint_estimate("ALPHA", axis, kStart + 2 * kHour, -3.6e-6))));
  }
  RotationRow r;
  r.station = "ALPHA";
  r.sensor = "sensor1";
  r.time = kStart + kHour;
  r.valid = true;
  r.angle_deg = {0.5, 0.5, 0.5};
  r.angle_sigma_deg = {0.1, 0.1, 0.1};
  EXPECT_TRUE(stored(s->put_rotation(r)));
  r.time = kStart + 2 * kHour;
  r.angle_deg = {0.0123, -0.0345, 0.00567};
  r.angle_sigma_deg = {0.0021, 0.0032, 0.0043};
  r.angle_sigma_statistical_deg = {0.001, 0.002, 0.003};
  r.angle_sigma_systematic_deg = {0.0018, 0.0025, 0.0031};
  r.sigma_total_deg = 0.0058;
  r.adopted = true;
  r.n = 2880;
  r.days = 2;
  EXPECT_TRUE(stored(s->put_rotation(r)));
  RotationRow r2;
  r2.station = "ALPHA";
  r2.sensor = "sensor2";
  r2.time = kStart + 2 * kHour;
  r2.valid = false;
  r2.reason = "the field's direction spans too little";
  EXPECT_TRUE(stored(s->put_rotation(r2)));
  StormRow st;
  st.station = "ALPHA";
  st.source = "sensor1";
  st.onset = kStart + 3 * kHour;
  st.minimum_time = st.onset + kHour;
  st.end = st.onset + 10 * kHour;
  st.delta_h_nt = -60.25;
  st.delta_h_scaled_nt = -70;
  st.storm_class = "weak";
  EXPECT_TRUE(stored(s->put_storm(st)));
  st.onset = kStart + 20 * kHour;
  st.minimum_time = st.onset + 2 * kHour;
  st.end = 0;  // goes on
  st.delta_h_nt = -120.5;
  st.delta_h_scaled_nt = -140;
  st.storm_class = "moderate";
  st.sudden_commencement = st.onset - 60 * kNsPerSecond;
  st.sudden_commencement_nt = 22.5;
  EXPECT_TRUE(stored(s->put_storm(st)));
  st.source = "ESK";
  st.delta_h_scaled_nt = -110;
  EXPECT_TRUE(stored(s->put_storm(st)));
  const int ks[8] = {2, 5, 3, 5, 1, 0, 4, 2};
  for (int i = 0; i < 8; ++i) {
    EXPECT_TRUE(stored(s->put_kindex(k_row("ALPHA", "sensor1", kStart + i * 3 * kHour, ks[i], false))));
    if (i < 4) {
      EXPECT_TRUE(stored(s->put_kindex(k_row("ALPHA", "ESK", kStart + i * 3 * kHour, ks[i] + 1, false))));
    }
  }
  EXPECT_TRUE(stored(s->put_kindex(k_row("ALPHA", "ESK", kStart + 12 * kHour, 7, true))));
  s->commit();
}

// BRAVO (store b): a regression-only estimate (a row without the adopted value: schema 1's kind), nothing
// else but a provisional K.
void write_bravo(const std::filesystem::path& db) {
  auto s = open_store(db);
  ASSERT_TRUE(s);
  s->begin();
  put_minute(*s, "BRAVO", kStart);
  EstimateRow e;
  e.station = "BRAVO";
  e.axis = "Z1";
  e.time = kStart + kHour;
  e.per_c = 1.25e-6;
  e.stderr_per_c = 4e-7;
  e.status = "ok";
  EXPECT_TRUE(stored(s->put_estimate(e)));
  EXPECT_TRUE(stored(s->put_kindex(k_row("BRAVO", "sensor1", kStart, 3, true))));
  s->commit();
}

class NetworkSummary : public ::testing::Test {
 protected:
  void SetUp() override {
    write_alpha(dir_ / "a.sqlite");
    write_bravo(dir_ / "b.sqlite");
  }
  std::string q(const std::string& name) const { return "'" + (dir_ / name).string() + "'"; }
  test::TempDir dir_;
};

TEST_F(NetworkSummary, EveryStationSideBySideAsMarkdownAndJson) {
  // BRAVO's store first: the summary is in station order whatever the order of --db.
  const auto r = test::run_moura(
      "network-summary --db " + q("b.sqlite") + " --db " + q("a.sqlite") + " --json " + q("summary.json"),
      dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(test::read_all(dir_ / "summary.json"));
  EXPECT_EQ(j["format"], "moura.network-summary/1");
  ASSERT_EQ(j["stations"].size(), 2u);
  const json& a = j["stations"][0];
  const json& b = j["stations"][1];
  EXPECT_EQ(a["station"], "ALPHA");
  EXPECT_EQ(b["station"], "BRAVO");
  EXPECT_EQ(a["db"], (dir_ / "a.sqlite").string());
  EXPECT_EQ(a["first_minute"], "2013-02-21T00:00:00Z");
  EXPECT_EQ(a["last_minute"], "2013-02-21T01:59:00Z");

  // The latest estimate of each axis, in ppm/°C with its three σs.
  ASSERT_EQ(a["estimates"].size(), 4u);
  for (const char* axis : {"X1", "Y1", "Z1", "X2"}) {
    const json& e = a["estimates"][axis];
    EXPECT_EQ(e["source"], "joint_fit") << axis;
    EXPECT_DOUBLE_EQ(e["adopted_ppm_per_c"].get<double>(), -3.6) << axis;
    EXPECT_DOUBLE_EQ(e["sigma_ppm_per_c"].get<double>(), 0.5);
    EXPECT_DOUBLE_EQ(e["sigma_statistical_ppm_per_c"].get<double>(), 0.3);
    EXPECT_DOUBLE_EQ(e["sigma_systematic_ppm_per_c"].get<double>(), 0.4);
    EXPECT_FALSE(e["statistical_only"].get<bool>());
    EXPECT_EQ(e["time"], "2013-02-21T02:00:00Z");
  }
  // A regression alone: its standard error is statistical, and no total is claimed.
  const json& bz = b["estimates"]["Z1"];
  EXPECT_EQ(bz["source"], "regression");
  EXPECT_DOUBLE_EQ(bz["adopted_ppm_per_c"].get<double>(), 1.25);
  EXPECT_TRUE(bz["sigma_ppm_per_c"].is_null());
  EXPECT_DOUBLE_EQ(bz["sigma_statistical_ppm_per_c"].get<double>(), 0.4);
  EXPECT_TRUE(bz["statistical_only"].get<bool>());

  // Rotations: the latest of sensor 1 (valid, adopted) and sensor 2's refusal with its reason.
  const json& r1 = a["rotations"]["sensor1"];
  EXPECT_TRUE(r1["valid"].get<bool>());
  EXPECT_TRUE(r1["adopted"].get<bool>());
  EXPECT_DOUBLE_EQ(r1["angle_deg"][1].get<double>(), -0.0345);
  EXPECT_DOUBLE_EQ(r1["angle_sigma_deg"][2].get<double>(), 0.0043);
  EXPECT_DOUBLE_EQ(r1["angle_sigma_systematic_deg"][0].get<double>(), 0.0018);
  EXPECT_DOUBLE_EQ(r1["sigma_total_deg"].get<double>(), 0.0058);
  EXPECT_FALSE(a["rotations"]["sensor2"]["valid"].get<bool>());
  EXPECT_EQ(a["rotations"]["sensor2"]["reason"], "the field's direction spans too little");
  EXPECT_TRUE(b["rotations"].empty());

  // Streams: sensors first, then the observatory; every storm, and the K finals with the first largest.
  ASSERT_EQ(a["streams"].size(), 3u);
  const json& s1 = a["streams"]["sensor1"];
  ASSERT_EQ(s1["storms"].size(), 2u);
  EXPECT_EQ(s1["storms"][1]["class"], "moderate");
  EXPECT_TRUE(s1["storms"][1]["end"].is_null());
  EXPECT_DOUBLE_EQ(s1["storms"][1]["delta_h_nt"].get<double>(), -120.5);
  EXPECT_DOUBLE_EQ(s1["storms"][1]["sudden_commencement_nt"].get<double>(), 22.5);
  EXPECT_TRUE(s1["storms"][0]["sudden_commencement"].is_null());
  EXPECT_EQ(s1["kindex"]["finals"], 8);
  EXPECT_EQ(s1["kindex"]["max_k"], 5);
  EXPECT_EQ(s1["kindex"]["max_k_start"], "2013-02-21T03:00:00Z");
  EXPECT_EQ(s1["kindex"]["max_g"], g_scale(5));
  EXPECT_TRUE(s1["kindex"]["provisional"].is_null());
  const json& esk = a["streams"]["ESK"];
  EXPECT_EQ(esk["storms"].size(), 1u);
  EXPECT_EQ(esk["kindex"]["finals"], 4);
  EXPECT_EQ(esk["kindex"]["max_k"], 6);
  EXPECT_EQ(esk["kindex"]["provisional"]["k"], 7);  // the provisional is not a final's maximum
  EXPECT_TRUE(a["streams"]["sensor2"]["storms"].empty());
  EXPECT_TRUE(b["streams"]["sensor1"]["kindex"]["max_k"].is_null());

  // The table: one row per station and stream, the same figures.
  EXPECT_NE(r.out.find("| ALPHA | sensor1 | -3.600 ± 0.500 (stat 0.300, sys 0.400; joint_fit) |"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("N 0.0123 ± 0.0021, E -0.0345 ± 0.0032, D 0.0057 ± 0.0043 (total 0.0058; adopted)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("2 (strongest moderate at 2013-02-21T20:00Z, ΔH -120.5 nT)"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("max 5 (G1) at 2013-02-21T03Z; 8 final"), std::string::npos) << r.out;
  EXPECT_NE(
      r.out.find("| ALPHA | sensor2 | -3.600 ± 0.500 (stat 0.300, sys 0.400; joint_fit) | none stored | "
                 "none stored | not valid: the field's direction spans too little | 0 | none |"),
      std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("| ALPHA | ESK |  |  |  |  | 1 (strongest moderate"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| BRAVO | sensor1 | none stored | none stored | 1.250 ± 0.400 (statistical only; "
                       "regression) | none stored | 0 | no final |"),
            std::string::npos)
      << r.out;

  // --json - alone: the JSON on stdout, the same as the file.
  const auto r2 =
      test::run_moura("network-summary --db " + q("a.sqlite") + " --db " + q("b.sqlite") + " --json -", dir_);
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(json::parse(r2.out), j);
}

TEST_F(NetworkSummary, StoresThatCannotBeSummarisedAreRefusedByName) {
  auto r = test::run_moura("network-summary --db " + q("a.sqlite") + " --db " + q("a.sqlite"), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("station 'ALPHA' is also in " + (dir_ / "a.sqlite").string()), std::string::npos)
      << r.err;
  r = test::run_moura("network-summary --db " + q("a.sqlite") + " --db " + q("none.sqlite"), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find((dir_ / "none.sqlite").string() + ": no such file"), std::string::npos) << r.err;
  open_store(dir_ / "empty.sqlite");
  r = test::run_moura("network-summary --db " + q("empty.sqlite"), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("holds no station"), std::string::npos) << r.err;
  test::write_all(dir_ / "junk.sqlite", "not a database\n");
  r = test::run_moura("network-summary --db " + q("junk.sqlite"), dir_);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_FALSE(r.err.empty());
}

}  // namespace
}  // namespace moura
