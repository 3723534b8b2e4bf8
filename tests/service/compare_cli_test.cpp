// `moura compare` end to end: `moura simulate` makes a day of 1 Hz frames from the Halloween storm's
// first day at ESK (the true instrument's Z2 ΔOFFSET differs from the calibration's), `moura compare`
// reads them with the same ESK minutes as the reference. The JSON has the schema of
// docs/comparison.md; the same input gives the same bytes; bad input gives exit 2 and a location.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <regex>
#include <string>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace moura {
namespace {

std::string q(const std::filesystem::path& p) {
  return "'" + p.string() + "'";
}

std::filesystem::path shipped_config() {
  return std::filesystem::path(MOURA_SOURCE_DIR) / "config" / "moura-qm.toml";
}

// The shipped config with Z2's ΔOFFSET replaced (the simulator's "true" instrument).
std::string with_z2_drift(const std::string& toml, const std::string& value) {
  const std::string key = "offset_drift_per_c = -0.0379";
  std::string s = toml;
  const auto at = s.find(key);
  EXPECT_NE(at, std::string::npos);
  s.replace(at, key.size(), "offset_drift_per_c = " + value);
  return s;
}

class CompareCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::have_shared()) GTEST_SKIP() << "skipped: " << test::shared_dir() << " is absent (CI has it)";
    truth_ = dir_ / "truth.toml";
    test::write_all(truth_, with_z2_drift(test::read_all(shipped_config()), "-0.0339"));
    raw_ = dir_ / "raw.csv";
    const auto r = test::run_moura("simulate --config " + q(truth_) + " --reference " + q(reference()) +
                                       " --out " + q(raw_) + " --seed 5",
                                   dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static std::filesystem::path reference() { return test::iaga_data("esk20031029dmin.min"); }
  test::RunResult compare(const std::filesystem::path& config, const std::filesystem::path& raw,
                          const std::filesystem::path& out) {
    return test::run_moura("compare --config " + q(config) + " --raw " + q(raw) + " --reference " +
                               q(reference()) + " --out " + q(out),
                           dir_);
  }
  test::TempDir dir_;
  std::filesystem::path truth_, raw_;
};

TEST_F(CompareCommand, SimulateThenCompareGivesTheDocumentedJson) {
  const auto out = dir_ / "result.json";
  const auto r = compare(shipped_config(), raw_, out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::read_all(out));
  EXPECT_EQ(j["schema"], "moura.compare/1");
  EXPECT_EQ(j["reference"]["observatory"], "ESK");
  EXPECT_GT(j["span"]["matched"].get<int>(), 1430);
  // No clock offset was injected: what is found is within 1 s of zero.
  ASSERT_TRUE(j["clock_offset_s"].is_number()) << j["clock_offset"].dump();
  EXPECT_LT(std::abs(j["clock_offset_s"].get<double>()), 1.0);
  // The box is where the config says, but sensor 2's uncorrected Z2 drift (≈ 70 nT over the day's
  // 10 °C, in step with the daily variation) pulls the rotation fit: measured 1.12° here, 0.15° when
  // the true instrument is the calibration's. The rotation is estimated before the drift is known.
  ASSERT_TRUE(j["rotation"]["valid"].get<bool>()) << j["rotation"].dump();
  EXPECT_LT(j["rotation"]["difference_from_configured_deg"].get<double>(), 1.5);
  EXPECT_EQ(j["rotation"]["matrix"].size(), 3u);
  EXPECT_TRUE(j["rotation"]["uncertainty_deg"]["down"].is_number());
  for (const char* axis : {"X1", "Y1", "Z1", "X2", "Y2", "Z2"}) {
    const auto& a = j["axes"][axis]["offset_drift"];
    ASSERT_TRUE(a.contains("eq22_ppm_per_c")) << axis;
    for (const char* k : {"per_c", "stderr_per_c", "bias_nt", "temperature_span_c", "n"})
      EXPECT_TRUE(a["regression"].contains(k)) << axis << " " << k;
    EXPECT_TRUE(j["axes"][axis]["residual_rms_nt"]["before"].is_number()) << axis;
    EXPECT_TRUE(j["axes"][axis]["residual_rms_nt"]["after"].is_number()) << axis;
    EXPECT_TRUE(j["axes"][axis]["suppressed_frames"].is_number()) << axis;
  }
  // Z2: true ΔOFFSET −0.0339 /°C against the applied −0.0379 (a day of 0–10 °C). One day is too few
  // 12 h clusters for the regression's standard error (8 needed), so it declines and says why; Eq. 22
  // (one day at T_SPT ≈ 5 °C against T_OFFSET = 19.21 °C) finds it within 2·10⁻⁴ °C⁻¹.
  const auto& z2 = j["axes"]["Z2"]["offset_drift"];
  EXPECT_FALSE(z2["regression"]["valid"].get<bool>());
  EXPECT_NE(z2["regression"]["reason"].get<std::string>().find("clusters"), std::string::npos);
  ASSERT_TRUE(z2["eq22_valid"].get<bool>()) << z2.dump();
  EXPECT_NEAR(z2["eq22_per_c"].get<double>(), -0.0339, 2e-4) << z2.dump();
  EXPECT_NEAR(z2["eq22_ppm_per_c"].get<double>(), -33900, 200) << z2.dump();
  EXPECT_EQ(z2["new_source"], "eq22");
  EXPECT_LT(j["axes"]["Z2"]["residual_rms_nt"]["after"].get<double>(),
            j["axes"]["Z2"]["residual_rms_nt"]["before"].get<double>());
  EXPECT_TRUE(j["residual_rms_nt"]["X"]["before"].is_number());
  // Table 13's default rates: Y2 and Z2 lose ≈ 4 % of their frames.
  EXPECT_GT(j["axes"]["Z2"]["suppressed_frames"].get<int>(), 2000);
  // The Halloween storm's first day: each stream has its storm list; the ESK one is flagged.
  bool esk = false, sensor = false;
  for (const auto& e : j["storms"]) {
    for (const char* k :
         {"source", "onset", "minimum_time", "delta_h_nt", "class", "end", "sudden_commencement"})
      EXPECT_TRUE(e.contains(k)) << k;
    esk = esk || e["source"] == "ESK";
    sensor = sensor || e["source"] == "sensor1";
  }
  EXPECT_TRUE(esk);
  EXPECT_TRUE(sensor);
  EXPECT_EQ(j["storm_agreement_pairs"].size(), 3u);
  EXPECT_TRUE(j["storm_agreement"]["score"].is_number());
  // Every offset-drift estimate of the run, six at the end of each hourly block and six at the end.
  ASSERT_TRUE(j["estimates"].is_array());
  EXPECT_EQ(j["estimates"].size() % 6, 0u);
  EXPECT_GE(j["estimates"].size(), 23u * 6);
  const auto& last_z2 = j["estimates"].back();
  EXPECT_EQ(last_z2["axis"], "Z2");
  EXPECT_TRUE(last_z2["per_c"].is_null());
  EXPECT_EQ(last_z2["status"].get<std::string>().rfind("eq22 only: ", 0), 0u) << last_z2.dump();
  EXPECT_EQ(last_z2["eq22_ppm_per_c"], z2["eq22_ppm_per_c"]);
}

// `estimates` lists what the live service stores (service/rows.hpp's estimate_row()), in order. With
// 5-minute drift blocks (clusters of an hour) one day is enough for the regression to be valid.
TEST_F(CompareCommand, EstimatesListEveryOffsetDriftEstimateInOrderWithFullPrecision) {
  const auto config = dir_ / "blocks.toml";
  test::write_all(config, test::read_all(shipped_config()) + "\n[comparison]\ndrift_block_s = 300\n");
  const auto out = dir_ / "result.json";
  const auto r = compare(config, raw_, out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::read_all(out));
  const auto& estimates = j["estimates"];
  ASSERT_TRUE(estimates.is_array());
  ASSERT_GE(estimates.size(), 287u * 6);
  ASSERT_EQ(estimates.size() % 6, 0u);
  constexpr std::array<const char*, 6> kAxes{"X1", "Y1", "Z1", "X2", "Y2", "Z2"};
  std::array<std::string, 6> previous;  // per axis: `time` is the axis' latest sample
  std::size_t ok = 0;
  for (std::size_t k = 0; k < estimates.size(); ++k) {
    const auto& e = estimates[k];
    for (const char* key : {"time", "axis", "eq22_ppm_per_c", "per_c", "stderr_per_c", "bias_nt",
                            "temperature_span_c", "n", "status"})
      ASSERT_TRUE(e.contains(key)) << k << " " << key;
    EXPECT_EQ(e["axis"], kAxes[k % 6]) << k;
    const std::string time = e["time"].get<std::string>();
    EXPECT_GT(time, previous[k % 6]) << k;  // ISO 8601 with Z: text order is time order
    previous[k % 6] = time;
    if (e["status"] == "ok") {
      ++ok;
      EXPECT_TRUE(e["per_c"].is_number() && e["stderr_per_c"].is_number() && e["bias_nt"].is_number()) << k;
    } else {
      EXPECT_TRUE(e["per_c"].is_null()) << k;
      EXPECT_FALSE(e["status"].get<std::string>().empty()) << k;
    }
  }
  // The first block has too few samples; most later ones are valid.
  EXPECT_NE(estimates[0]["status"], "ok");
  EXPECT_GT(ok, estimates.size() / 2);
  // The last six are the run's final estimates, those of `axes` (there rounded to 7 decimals, here
  // to 12 and 15: a live-against-replay check can compare at 1e-12 °C⁻¹).
  for (std::size_t i = 0; i < 6; ++i) {
    const auto& e = estimates[estimates.size() - 6 + i];
    const auto& a = j["axes"][kAxes[i]]["offset_drift"];
    ASSERT_EQ(e["status"], "ok") << kAxes[i] << ": " << e.dump();
    ASSERT_TRUE(a["regression"]["valid"].get<bool>()) << kAxes[i];
    const double per_c = e["per_c"].get<double>(), stderr_per_c = e["stderr_per_c"].get<double>();
    EXPECT_NEAR(per_c, a["regression"]["per_c"].get<double>(), 0.51e-7) << kAxes[i];
    EXPECT_NE(per_c, a["regression"]["per_c"].get<double>()) << kAxes[i] << ": more decimals than axes";
    EXPECT_NEAR(stderr_per_c, a["regression"]["stderr_per_c"].get<double>(), 0.51e-7) << kAxes[i];
    EXPECT_NEAR(per_c, std::round(per_c * 1e12) / 1e12, 1e-18) << kAxes[i];
    EXPECT_EQ(e["n"], a["regression"]["n"]) << kAxes[i];
    EXPECT_EQ(e["eq22_ppm_per_c"], a["eq22_ppm_per_c"]) << kAxes[i];
    EXPECT_EQ(e["bias_nt"], a["regression"]["bias_nt"]) << kAxes[i];
    EXPECT_EQ(e["temperature_span_c"], a["regression"]["temperature_span_c"]) << kAxes[i];
  }
  std::printf("%zu estimates, %zu valid; last Z2: %s\n", estimates.size(), ok,
              estimates.back().dump().c_str());
}

TEST_F(CompareCommand, ReplayGivesByteIdenticalJson) {
  const auto a = compare(shipped_config(), raw_, dir_ / "a.json");
  const auto b = compare(shipped_config(), raw_, dir_ / "b.json");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const std::string ja = test::read_all(dir_ / "a.json"), jb = test::read_all(dir_ / "b.json");
  EXPECT_GT(ja.size(), 1000u);
  EXPECT_EQ(ja, jb);
}

TEST_F(CompareCommand, BadInputIsExit2WithALocation) {
  // A config with an unknown key in [comparison].
  const auto bad_config = dir_ / "bad.toml";
  test::write_all(bad_config, test::read_all(shipped_config()) + "\n[comparison]\nhorizon = 5\n");
  auto r = compare(bad_config, raw_, dir_ / "x.json");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(std::regex_search(r.err, std::regex(R"(bad\.toml:\d+:\d+: comparison\.horizon: unknown key)")))
      << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "x.json"));
  // A raw file with a wrong header.
  const auto bad_raw = dir_ / "bad.csv";
  test::write_all(bad_raw, "time,seq\n");
  r = compare(shipped_config(), bad_raw, dir_ / "x.json");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.csv:1"), std::string::npos) << r.err;
  // A bad data line is located and dropped; the run goes on.
  std::string text = test::read_all(raw_);
  const auto second_line = text.find('\n') + 1;
  text.insert(second_line, "2003-10-29T00:00:00Z,garbage\n");
  const auto damaged = dir_ / "damaged.csv";
  test::write_all(damaged, text);
  r = compare(shipped_config(), damaged, dir_ / "ok.json");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("damaged.csv:2:"), std::string::npos) << r.err;
  const auto j = nlohmann::json::parse(test::read_all(dir_ / "ok.json"));
  EXPECT_EQ(j["frame_check"]["malformed"].get<int>(), 1);
  // A missing reference file is a usage error.
  r = test::run_moura("compare --config " + q(shipped_config()) + " --raw " + q(raw_) + " --reference " +
                          q(dir_ / "none.min") + " --out " + q(dir_ / "y.json"),
                      dir_);
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace moura
