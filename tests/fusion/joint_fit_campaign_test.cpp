// The joint fit end to end through the REAL frame-level simulator (fusion/simulator, what `moura simulate`
// runs) and Comparison with ComparisonOutputs::joint_fit (what `moura compare` runs): seeded 5-day 1 Hz
// campaigns with the confounders of issue 16 — the lab ΔOFFSET off by 5–30 %, the configured azimuth off
// by up to 1°, a true ΔGAIN that differs from the lab's (drawn from the lab's σ), a thermal lag, clouds,
// Table 13's transmission errors and a clock offset of a few seconds — the adopted ΔOFFSETs must cover the
// truth as their σ say. Prints the z-scores and the rotation, clock and τ errors (MOURA_JOINT_FIT_VERBOSE:
// every axis). MOURA_JOINT_FIT_CAMPAIGNS=N sets the number of campaigns per table.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "fusion/comparison.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/simulator.hpp"
#include "fusion/synthetic_field.hpp"

namespace moura {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

struct AxisLab {
  double gain, dgain, tg, offset, toff, doffset;
};
// Table 5.
constexpr std::array<AxisLab, 6> kTable5{{{0.910, -0.00370, 25.9, 764, 18.13, -0.0037},
                                          {0.902, -0.00382, 25.9, -1130, 18.13, -0.00450},
                                          {0.832, -0.00384, 25.9, 1582, 18.13, -0.00352},
                                          {0.815, -0.00591, 25.6, 1107, 19.21, -0.00200},
                                          {0.807, -0.00621, 25.6, -538, 19.21, -0.00794},
                                          {0.783, -0.00616, 25.6, 1427, 19.21, -0.0379}}};

InstrumentConfig table5_instrument(double azimuth_deg) {
  InstrumentConfig in;
  for (std::size_t i = 0; i < 6; ++i) {
    SensorConfig& s = in.sensor[i / 3];
    const AxisLab& a = kTable5[i];
    s.gain_reference_temperature_c = a.tg;
    s.offset_reference_temperature_c = a.toff;
    AxisCalibration& c = s.axis[i % 3];
    c.gain = a.gain;
    c.gain_drift_per_c = a.dgain;
    c.offset_nt = a.offset;
    c.offset_drift_per_c = a.doffset;
  }
  in.orientation.kind = OrientationConfig::Kind::azimuth;
  in.orientation.azimuth_deg = azimuth_deg;
  in.tilt.mode = TiltConfig::Mode::fixed;
  return in;
}

struct Outcome {
  std::array<double, 6> z{};
  std::array<double, 2> rotation_error_deg{}, rotation_sigma_deg{}, tau_error_s{}, tau_sigma_s{};
  double clock_error_s = 0, clock_sigma_s = 0;
  bool valid = false;
};

// What a campaign holds beyond the defaults, for bisecting a miss (docs/joint_fit.md, "Coverage"); the
// environment sets them for a manual run: MOURA_JOINT_FIT_LAG_SCALE (τ × this), MOURA_JOINT_FIT_CLOUDS
// (events per day), MOURA_JOINT_FIT_ONSET_S, MOURA_JOINT_FIT_TMP_NOISE (°C), MOURA_JOINT_FIT_GAIN_EXACT (the
// true ΔGAIN = the lab's), MOURA_JOINT_FIT_DAYS.
struct Knobs {
  double lag_scale = 1, clouds_per_day = 2, cloud_onset_s = 600, tmp_noise_c = 0.01;
  bool gain_exact = false;
  static Knobs from_environment() {
    Knobs k;
    const auto num = [](const char* name, double& v) {
      if (const char* e = std::getenv(name)) v = std::atof(e);
    };
    num("MOURA_JOINT_FIT_LAG_SCALE", k.lag_scale);
    num("MOURA_JOINT_FIT_CLOUDS", k.clouds_per_day);
    num("MOURA_JOINT_FIT_ONSET_S", k.cloud_onset_s);
    num("MOURA_JOINT_FIT_TMP_NOISE", k.tmp_noise_c);
    k.gain_exact = std::getenv("MOURA_JOINT_FIT_GAIN_EXACT") != nullptr;
    return k;
  }
};

Outcome run_campaign(std::uint64_t seed, int days, bool lag, const Knobs& knobs) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1, 1);
  std::normal_distribution<double> normal(0, 1);

  const double azimuth = 2.0;
  InstrumentConfig lab = table5_instrument(azimuth);
  InstrumentConfig truth = table5_instrument(azimuth + uni(rng));  // the configured azimuth ≤ 1° off
  for (std::size_t i = 0; i < 6; ++i) {
    AxisCalibration& t = truth.sensor[i / 3].axis[i % 3];
    const AxisCalibration& l = lab.sensor[i / 3].axis[i % 3];
    const double off = (0.05 + 0.25 * std::abs(uni(rng))) * (uni(rng) < 0 ? -1 : 1);
    t.offset_drift_per_c = l.offset_drift_per_c * (1 + off);                           // lab off by 5–30 %
    t.gain_drift_per_c = l.gain_drift_per_c + l.gain_drift_sigma_per_c * normal(rng);  // within the lab's σ
    if (knobs.gain_exact) t.gain_drift_per_c = l.gain_drift_per_c;
  }
  SimulatorConfig sim;
  sim.seed = seed;
  sim.start = 1361404800LL * kNsPerSecond;
  sim.thermal_lag_s = {300 + 600 * std::abs(uni(rng)), 300 + 600 * std::abs(uni(rng))};
  if (!lag) sim.thermal_lag_s = {0, 0};
  for (double& tau : sim.thermal_lag_s)
    tau *= knobs.lag_scale;
  sim.cloud_events_per_day = knobs.clouds_per_day;
  sim.cloud_onset_s = knobs.cloud_onset_s;
  sim.temperature.noise_c = knobs.tmp_noise_c;
  sim.temperature.amplitude_c = 4;
  const double clock_s = 5 * uni(rng);  // MOURA's clock ahead by this

  SyntheticFieldOptions fo;
  fo.x0 = 25900, fo.y0 = -450, fo.z0 = 36300;
  fo.seed = seed * 7 + 1;
  fo.noise_nt = 0.05;
  fo.walk_nt_per_sqrt_h = 3;
  SyntheticField field(fo);

  ComparisonOutputs outputs;
  outputs.offset_drift = false;
  outputs.storms = false;
  outputs.joint_fit = true;
  Comparison cmp(lab, ComparisonConfig{}, "SYN", outputs);
  Simulator simulator(truth, sim);
  MinuteFilter reference(3);

  const auto n = static_cast<std::size_t>(days) * 86400;
  constexpr std::size_t kChunk = 3600;
  for (std::size_t k0 = 0; k0 < n; k0 += kChunk) {
    const std::vector<FieldSample> b =
        field.generate(sim.start + static_cast<TimeNs>(k0) * kNsPerSecond, kNsPerSecond, kChunk);
    for (const FieldSample& s : b) {
      const std::array<double, 3> v{s.x, s.y, s.z};
      reference.push(s.time, v);
      while (auto m = reference.pop())
        cmp.push_reference(m->time, m->value[0], m->value[1], m->value[2],
                           std::numeric_limits<double>::quiet_NaN());
      SimulatedFrame f = simulator.next(s.time, {s.x, s.y, s.z});
      if (f.lost) continue;
      if (f.crc_damaged) {
        cmp.reject_line(true);
        continue;
      }
      f.frame.time += static_cast<TimeNs>(std::llround(clock_s * 1e9));
      cmp.push_frame(f.frame);
    }
  }
  reference.finish();
  while (auto m = reference.pop())
    cmp.push_reference(m->time, m->value[0], m->value[1], m->value[2],
                       std::numeric_limits<double>::quiet_NaN());
  cmp.finish();
  const ComparisonResult r = cmp.result();

  Outcome out;
  if (!r.joint_fit) return out;
  const JointFitResult& jf = *r.joint_fit;
  out.valid = jf.sensor[0].valid && jf.sensor[1].valid;
  for (std::size_t i = 0; i < 6; ++i) {
    const AxisComparison& a = r.axes[i];
    const double t = truth.sensor[i / 3].axis[i % 3].offset_drift_per_c;
    out.z[i] = (a.new_per_c - t) / a.new_sigma_per_c;
    const JointFitAxisResult& ja = jf.sensor[i / 3].axes[i % 3];
    if (std::getenv("MOURA_JOINT_FIT_VERBOSE") != nullptr)
      std::printf(
          "  %s: truth %.6f lab %.6f new %.6f σ %.6f (stat %.6f sys %.6f) ΔGAIN truth %.7f fit %.7f±%.7f ρ "
          "%.3f\n",
          a.axis.c_str(), t, a.applied_per_c, a.new_per_c, a.new_sigma_per_c, a.new_sigma_statistical_per_c,
          a.new_sigma_systematic_per_c, truth.sensor[i / 3].axis[i % 3].gain_drift_per_c,
          ja.gain_drift_per_c.value, ja.gain_drift_per_c.sigma, ja.offset_gain_correlation);
    if (std::getenv("MOURA_JOINT_FIT_VERBOSE") != nullptr) {
      // κ = OFFSET·δO/GAIN − δG·q̄, what the data determine best.
      const double kappa =
          kTable5[i].offset * (t - a.applied_per_c) / kTable5[i].gain -
          (truth.sensor[i / 3].axis[i % 3].gain_drift_per_c - kTable5[i].dgain) * ja.mean_projection_nt;
      std::printf("    κ %+.4f ± %.4f nT/°C (truth %+.4f)\n", ja.thermal_nt_per_c.value,
                  ja.thermal_nt_per_c.sigma, kappa);
    }
    EXPECT_EQ(a.new_source, "joint_fit") << seed << " " << a.axis;
  }
  for (std::size_t s = 0; s < 2; ++s) {
    const JointFitSensorResult& js = jf.sensor[s];
    const Eigen::Matrix3d d = js.rotation * simulator.box_to_station().transpose();
    out.rotation_error_deg[s] = std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) / kDeg;
    double v = 0;
    for (const Uncertain& u : js.angle_deg)
      v += u.sigma * u.sigma;
    out.rotation_sigma_deg[s] = std::sqrt(v);
    out.tau_error_s[s] = js.tau_s.value - sim.thermal_lag_s[s];
    out.tau_sigma_s[s] = js.tau_s.sigma;
    if (std::getenv("MOURA_JOINT_FIT_VERBOSE") != nullptr)
      std::printf("  sensor %zu: %zu rows, %zu gated, %zu lag-unresolved, τ %.1f s\n", s + 1, js.n,
                  js.gated_minutes, js.lag_unresolved_minutes, sim.thermal_lag_s[s]);
  }
  out.clock_error_s = jf.clock_s.value - clock_s;
  std::printf(
      "  clock: truth %+.3f s, joint fit %+.3f ± %.3f s (sensors %+.3f ± %.3f, %+.3f ± %.3f), correlation "
      "%+.3f s (valid %d)\n",
      clock_s, jf.clock_s.value, jf.clock_s.sigma, jf.sensor[0].clock_s.value, jf.sensor[0].clock_s.sigma,
      jf.sensor[1].clock_s.value, jf.sensor[1].clock_s.sigma, r.clock_offset.offset_s,
      r.clock_offset.valid ? 1 : 0);
  out.clock_sigma_s = jf.clock_s.sigma;
  return out;
}

// Coverage over a table of campaigns: the truth within 2σ and 3σ, rms z, the largest rotation and clock
// errors, and the clock's z.
struct Table {
  int within2 = 0, within3 = 0, total = 0;
  double zz = 0, max_rotation = 0, max_clock = 0, max_clock_z = 0, max_abs_z = 0;
  double rms() const { return total > 0 ? std::sqrt(zz / total) : 0; }
  double f2() const { return total > 0 ? static_cast<double>(within2) / total : 0; }
  double f3() const { return total > 0 ? static_cast<double>(within3) / total : 0; }
};

Table run_table(bool lag, int campaigns, std::uint64_t first_seed, int days = 5,
                const Knobs& knobs = Knobs::from_environment()) {
  if (const char* e = std::getenv("MOURA_JOINT_FIT_DAYS")) days = std::max(1, std::atoi(e));
  Table t;
  for (int c = 0; c < campaigns; ++c) {
    const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(c);
    const Outcome o = run_campaign(seed, days, lag, knobs);
    EXPECT_TRUE(o.valid) << "campaign " << seed;
    if (!o.valid) continue;
    std::printf("campaign %llu%s: z(ΔOFFSET) X1..Z2 =", static_cast<unsigned long long>(seed),
                lag ? " (thermal lag)" : "");
    for (std::size_t i = 0; i < 6; ++i)
      std::printf(" %+.2f", o.z[i]);
    std::printf("\n");
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_TRUE(std::isfinite(o.z[i])) << "campaign " << seed << " axis " << i;
      t.within2 += std::abs(o.z[i]) < 2 ? 1 : 0;
      t.within3 += std::abs(o.z[i]) < 3 ? 1 : 0;
      t.zz += o.z[i] * o.z[i];
      t.max_abs_z = std::max(t.max_abs_z, std::abs(o.z[i]));
      ++t.total;
    }
    std::printf(
        "  rotation error %.3f° / %.3f° (σ %.3f° / %.3f°), clock error %+.2f s (σ %.2f s), "
        "τ error %+.0f s / %+.0f s (σ %.1f / %.1f s)\n",
        o.rotation_error_deg[0], o.rotation_error_deg[1], o.rotation_sigma_deg[0], o.rotation_sigma_deg[1],
        o.clock_error_s, o.clock_sigma_s, o.tau_error_s[0], o.tau_error_s[1], o.tau_sigma_s[0],
        o.tau_sigma_s[1]);
    std::fflush(stdout);
    t.max_rotation = std::max({t.max_rotation, o.rotation_error_deg[0], o.rotation_error_deg[1]});
    t.max_clock = std::max(t.max_clock, std::abs(o.clock_error_s));
    t.max_clock_z = std::max(t.max_clock_z, std::abs(o.clock_error_s) / o.clock_sigma_s);
  }
  std::printf(
      "%s: ΔOFFSET within 2σ %d/%d (%.3f), within 3σ %d/%d (%.3f), rms z %.2f; max rotation error %.3f°, "
      "max clock error %.2f s (max |z| %.2f)\n",
      lag ? "thermal lag" : "no lag", t.within2, t.total, t.f2(), t.within3, t.total, t.f3(), t.rms(),
      t.max_rotation, t.max_clock, t.max_clock_z);
  return t;
}

int campaign_count(int fallback) {
  if (const char* e = std::getenv("MOURA_JOINT_FIT_CAMPAIGNS")) return std::max(1, std::atoi(e));
  return fallback;
}

// The coverage of the σs through the frame-level simulator, what CI runs: 4 campaigns of 4 days without a
// thermal lag (24 axis × campaign), every confounder of the simulator but the lag (docs/comparison.md,
// "Coverage"). It fails when coverage drops: before the fix of the errors in variables (docs/joint_fit.md)
// these same campaigns gave 2σ 0.58, 3σ 0.81. MOURA_JOINT_FIT_CAMPAIGNS=N for a longer table.
TEST(JointFitCampaign, CoverageThroughTheSimulator) {
  const Table t = run_table(false, campaign_count(4), 101, 4);
  EXPECT_GE(t.f2(), 0.85);
  EXPECT_GE(t.f3(), 0.95);
  EXPECT_GE(t.rms(), 0.5);
  EXPECT_LE(t.rms(), 1.6);
  EXPECT_LT(t.max_rotation, 0.1);
  EXPECT_LT(t.max_clock, 1.2);
  EXPECT_LT(t.max_clock_z, 3.5);
}

// A thermal lag of 300–900 s with the true ΔGAIN equal to the lab's, smooth temperatures (no clouds) and no
// TMP noise: 4 campaigns of 4 days (24 axis × campaign), what CI runs. ΔOFFSET's σ carries the lab's ΔGAIN σ
// (× |q̄|·GAIN/OFFSET), an error these campaigns do not have, so its z must stay small: the adopted ΔOFFSET
// is the axis's total thermal coefficient κ, well determined. Without keep_lab_gain_under_lag
// (JointFitOptions::lag_keeps_lab_gain) the data's separation of ΔGAIN from ΔOFFSET through the lagged
// sensor temperature pulls ΔGAIN (Z2 by −0.7…+1.8·10⁻⁴, rms 8·10⁻⁵, over 12 campaigns): these 24 gave |z| up
// to 2.00, six above 1 (Z1 of 101 and 102, X2 of 102, Z2 of 102–104); with it, |z| ≤ 0.10 (docs/joint_fit.md,
// "A thermal lag").
TEST(JointFitCampaign, ThermalLagWithTheLabGainThroughTheSimulator) {
  Knobs knobs;
  knobs.clouds_per_day = 0;
  knobs.tmp_noise_c = 0;
  knobs.gain_exact = true;
  const Table t = run_table(true, campaign_count(4), 101, 4, knobs);
  EXPECT_EQ(t.total, 6 * campaign_count(4));
  EXPECT_LT(t.max_abs_z, 1.0);
  EXPECT_LT(t.max_rotation, 0.1);
}

// The table with a thermal lag of 300–900 s and every confounder (docs/comparison.md, "Coverage of the σs"):
// 100 campaigns of 5 days (600 axis × campaign, ≈ 2–3 min CPU plain), so not in CI. Run it with
// --gtest_also_run_disabled_tests; MOURA_JOINT_FIT_CAMPAIGNS=N for another count (the goals are for ≥ 50).
TEST(JointFitCampaign, DISABLED_CoverageWithAThermalLagThroughTheSimulator) {
  const Table t = run_table(true, campaign_count(100), 101);
  EXPECT_GE(t.f2(), 0.90);
  EXPECT_GE(t.f3(), 0.99);
  EXPECT_GE(t.rms(), 0.5);
}

}  // namespace
}  // namespace moura
