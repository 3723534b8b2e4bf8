// `moura storms --kindex` end to end (docs/activity.md): the Halloween storm at Eskdalemuir with K9
// from the file's own K9-limit comment, --k9 over it, [activity] k9_nt of --config, a stream with
// no K9 (bad input), the storms list kept beside the K index in one JSON document, the text table; a
// MOURA sensor through simulate, calibrate and filter --calibrated; the [activity] keys' located errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "core/time.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

std::string q(const std::filesystem::path& p) {
  return "'" + p.string() + "'";
}

std::string esk_files() {
  std::string s;
  for (const char* f : {"esk20031029dmin.min", "esk20031030dmin.min", "esk20031031dmin.min"})
    s += " " + q(test::iaga_data(f));
  return s;
}

// `moura storms --json` of the three Halloween days with `extra` options: its "storms" array.
nlohmann::json storm_events(const std::string& extra, const test::TempDir& dir) {
  const auto r = test::run_moura("storms --json" + extra + " --reference" + esk_files(), dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out).at("storms");
}

// ESK's official K, 29–31 October 2003 (../shared/data/activity/esk-k-20031029-31.txt).
const int kOfficial[24] = {4, 3, 9, 7, 8, 8, 9, 9, 8, 5, 4, 4, 5, 5, 9, 9, 9, 6, 5, 6, 7, 5, 4, 4};

std::filesystem::path config_with(const test::TempDir& dir, const std::string& activity) {
  std::ifstream in(std::filesystem::path(MOURA_SOURCE_DIR) / "config" / "moura-qm.toml");
  std::ostringstream s;
  s << in.rdbuf() << "\n[activity]\n" << activity << "\n";
  const auto p = dir / "station.toml";
  std::ofstream(p) << s.str();
  return p;
}

TEST(KIndexCommand, JsonHasTheStormsAndEsksKFromItsOwnK9) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const auto r = test::run_moura("storms --kindex --json --reference" + esk_files(), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto doc = nlohmann::json::parse(r.out);
  ASSERT_TRUE(doc.is_object());
  ASSERT_TRUE(doc["storms"].is_array());
  ASSERT_GE(doc["storms"].size(), 1u);
  for (const char* key :
       {"source", "onset", "minimum_time", "delta_h_nt", "class", "end", "sudden_commencement"})
    EXPECT_TRUE(doc["storms"][0].contains(key)) << key;
  const auto& k = doc["kindex"];
  ASSERT_EQ(k.size(), 24u);
  int exact = 0;
  for (std::size_t i = 0; i < 24; ++i) {
    for (const char* key : {"source", "start", "k", "range_nt", "provisional"})
      EXPECT_TRUE(k[i].contains(key)) << key;
    EXPECT_EQ(k[i]["source"], "ESK");
    EXPECT_FALSE(k[i]["provisional"].get<bool>());
    exact += k[i]["k"].get<int>() == kOfficial[i];
    EXPECT_LE(std::abs(k[i]["k"].get<int>() - kOfficial[i]), 1) << i;
  }
  EXPECT_GE(exact, 21);
  EXPECT_EQ(k[0]["start"], "2003-10-29T00:00:00Z");
  EXPECT_EQ(k[1]["start"], "2003-10-29T03:00:00Z");
  EXPECT_EQ(k[23]["start"], "2003-10-31T21:00:00Z");
  const auto& days = doc["kindex_days"];
  ASSERT_EQ(days.size(), 3u);
  EXPECT_EQ(days[0]["date"], "2003-10-29");
  EXPECT_EQ(days[0]["k9_nt"], 750.0);  // the file's `# K9-limit 750`
  int sum = 0;
  for (std::size_t i = 0; i < 8; ++i)
    sum += k[i]["k"].get<int>();
  EXPECT_EQ(days[0]["k_sum"], sum);
  EXPECT_EQ(days[0]["g"], 5);  // K9 on the 29th: G5
  EXPECT_GT(days[0]["ak"].get<double>(), 150);
}

TEST(KIndexCommand, TheCommandLineK9ComesFirstAndTheTextHasATable) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const auto a = test::run_moura("storms --kindex --json --reference" + esk_files(), dir);
  const auto b = test::run_moura("storms --kindex --k9 500 --json --reference" + esk_files(), dir);
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const auto ka = nlohmann::json::parse(a.out)["kindex"], kb = nlohmann::json::parse(b.out)["kindex"];
  ASSERT_EQ(ka.size(), kb.size());
  int larger = 0;
  for (std::size_t i = 0; i < ka.size(); ++i) {
    EXPECT_GE(kb[i]["k"].get<int>(), ka[i]["k"].get<int>());
    larger += kb[i]["k"].get<int>() > ka[i]["k"].get<int>();
  }
  EXPECT_GT(larger, 0);
  EXPECT_EQ(nlohmann::json::parse(b.out)["kindex_days"][0]["k9_nt"], 500.0);
  const auto t = test::run_moura("storms --kindex --reference" + esk_files(), dir);
  ASSERT_EQ(t.exit_code, 0) << t.err;
  EXPECT_NE(t.out.find("K index (FMI), K9 750 nT from the file's K9-limit"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("2003-10-29   4"), std::string::npos) << t.out;
}

TEST(KIndexCommand, AStreamWithoutAK9IsBadInputUnlessTheConfigGivesOne) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const std::string bou = " --reference " + q(test::iaga_data("bou20141101vmin.min"));
  auto r = test::run_moura("storms --kindex --json" + bou, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bou20141101vmin.min: BOU: no K9 lower limit"), std::string::npos) << r.err;
  // Without --kindex the document has the storms and the commencements, no K index.
  r = test::run_moura("storms --json" + bou, dir);
  const auto plain = nlohmann::json::parse(r.out);
  EXPECT_EQ(plain["storms"], nlohmann::json::array());
  EXPECT_TRUE(plain["commencements"].is_array());
  EXPECT_FALSE(plain.contains("kindex"));
  r = test::run_moura("storms --kindex --json --config " + q(config_with(dir, "k9_nt = 600")) + bou, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto doc = nlohmann::json::parse(r.out);
  ASSERT_EQ(doc["kindex_days"].size(), 1u);
  EXPECT_EQ(doc["kindex_days"][0]["k9_nt"], 600.0);
  EXPECT_EQ(doc["kindex_days"][0]["intervals"], 8);  // one day alone: both edges truncated
}

// A MOURA sensor: the Halloween day at ESK through the instrument model (`moura simulate`, the paper's
// QM at 1 Hz), `moura calibrate`, `moura filter --calibrated` (sensor 2 to IAGA-2002 minutes) and
// `moura storms --kindex` with the station's [activity]: the sensor's K within 1 of ESK's official.
TEST(KIndexCommand, AMouraSensorGetsItsKThroughFilterCalibrated) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const auto qm = std::filesystem::path(MOURA_SOURCE_DIR) / "config" / "moura-qm.toml";
  auto r =
      test::run_moura("simulate --config " + q(qm) + " --reference " +
                          q(test::iaga_data("esk20031029dmin.min")) + " --rate 1 --out " + q(dir / "raw.csv"),
                      dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::run_moura(
      "calibrate --config " + q(qm) + " --in " + q(dir / "raw.csv") + " --out " + q(dir / "cal.csv"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::run_moura("filter --calibrated " + q(dir / "cal.csv") + " --sensor 2 --out " + q(dir / "s2.min"),
                      dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::run_moura("storms --kindex --json --config " +
                          q(config_with(dir, "k9_nt = 750\nlongitude_deg = 356.8")) + " --reference " +
                          q(dir / "s2.min"),
                      dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto doc = nlohmann::json::parse(r.out);
  const auto& k = doc["kindex"];
  ASSERT_EQ(k.size(), 8u);
  for (std::size_t i = 0; i < 8; ++i) {
    EXPECT_EQ(k[i]["source"], "MS2");
    EXPECT_LE(std::abs(k[i]["k"].get<int>() - kOfficial[i]), 1) << i << ": " << k[i];
  }
  EXPECT_EQ(doc["kindex_days"][0]["k9_nt"], 750.0);  // the station's: the file has no K9-limit
  ASSERT_GE(doc["storms"].size(), 1u);
  // A bad line is named with its place.
  std::ofstream(dir / "bad.csv")
      << "time_utc,seq,b1_n,b1_e,b1_d,b2_n,b2_e,b2_d,grad_n,grad_e,grad_d,h1,f1,h2,f2,"
         "tmp1,tmp2,alpha_deg,beta_deg,g,flags\n"
         "2003-10-29T00:00:00Z,1,1,2,3,4,x5,6,,,,1,1,1,1,20,20,0,0,1,0\n";
  r = test::run_moura("filter --calibrated " + q(dir / "bad.csv") + " --sensor 2 --out " + q(dir / "x.min"),
                      dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.csv:2:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("b2_e"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.min"));
}

TEST(KIndexCommand, ActivityKeysAreCheckedWithTheirPlace) {
  test::TempDir dir;
  auto r = test::run_moura("config check " + q(config_with(dir, "k9_nt = 20")), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("activity.k9_nt"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("[50, 5000]"), std::string::npos) << r.err;
  r = test::run_moura("config check " + q(config_with(dir, "k9 = 750")), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("activity.k9"), std::string::npos) << r.err;
  r = test::run_moura("config check " + q(config_with(dir, "k9_nt = 750\nlongitude_deg = 356.8")), dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // The live service's K9 of the reference stream: the same range.
  r = test::run_moura("config check " + q(config_with(dir, "k9_nt = 750\nreference_k9_nt = 6000")), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("activity.reference_k9_nt"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("[50, 5000]"), std::string::npos) << r.err;
  r = test::run_moura("config check " + q(config_with(dir, "k9_nt = 500\nreference_k9_nt = 750")), dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

// --recovery-hold (docs/activity.md: measured on ESK 2012–2016, not adopted as the default) reaches the
// detector: the three Halloween storms are three with the default 6 h and one still open with 48 h; a
// hold outside 0.25–48 h is refused.
TEST(StormsCommand, RecoveryHoldReachesTheDetector) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const auto events = [&](const std::string& extra) { return storm_events(extra, dir); };
  const auto by_default = events("");
  ASSERT_EQ(by_default.size(), 3u);
  for (const auto& e : by_default)
    EXPECT_FALSE(e["end"].is_null());
  const auto long_hold = events(" --recovery-hold 48");
  ASSERT_EQ(long_hold.size(), 1u);
  EXPECT_TRUE(long_hold[0]["end"].is_null());
  EXPECT_EQ(long_hold[0]["onset"], by_default[0]["onset"]);
  const auto r = test::run_moura("storms --recovery-hold 0 --reference" + esk_files(), dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--recovery-hold"), std::string::npos) << r.err;
}

// --baseline-expectile (docs/activity.md: measured on ESK 2012–2016, not adopted) reaches the detector:
// an upper baseline learnt from the quiet hours of 29 October 2003 puts the first storm's onset (ΔH
// leaving −10 nT) earlier than the mean baseline does (05:37 against 06:02 UT), the three storms stay
// three; an expectile outside 0.05–0.95 is refused.
TEST(StormsCommand, BaselineExpectileReachesTheDetector) {
  MOURA_REQUIRE_SHARED();
  test::TempDir dir;
  const auto events = [&](const std::string& extra) { return storm_events(extra, dir); };
  const auto by_default = events("");
  const auto same = events(" --baseline-expectile 0.5");
  const auto upper = events(" --baseline-expectile 0.9");
  ASSERT_EQ(by_default.size(), 3u);
  ASSERT_EQ(upper.size(), 3u);
  EXPECT_EQ(same, by_default);
  const auto onset = [](const nlohmann::json& e) { return *parse_iso8601(e["onset"].get<std::string>()); };
  EXPECT_LT(onset(upper[0]), onset(by_default[0]) - 10 * kNsPerMinute);
  const auto r = test::run_moura("storms --baseline-expectile 1 --reference" + esk_files(), dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--baseline-expectile"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace moura
