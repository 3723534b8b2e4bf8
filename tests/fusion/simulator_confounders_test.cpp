// The simulator's confounders of issue 16 ([simulator] keys): each one changes only what it should, and
// the defaults leave the frames as they were (the other simulator tests check those bit for bit).
#include <gtest/gtest.h>

#include <cmath>

#include "fusion/simulator.hpp"

namespace moura {
namespace {

InstrumentConfig instrument() {
  InstrumentConfig in;
  for (auto& s : in.sensor)
    for (auto& a : s.axis) {
      a.gain = 0.9;
      a.gain_drift_per_c = -0.004;
      a.offset_nt = 1000;
      a.offset_drift_per_c = -0.004;
    }
  return in;
}

std::vector<SimulatedFrame> run(const SimulatorConfig& sim, int n = 7200) {
  Simulator s(instrument(), sim);
  std::vector<SimulatedFrame> out;
  for (int k = 0; k < n; ++k) {
    const TimeNs t = sim.start + static_cast<TimeNs>(k) * 10 * kNsPerSecond;
    const double h = static_cast<double>(k) * 10 / 3600;
    out.push_back(s.next(t, {25900 + 30 * std::sin(h), -450 + 10 * std::cos(h), 36300}));
  }
  return out;
}

SimulatorConfig base() {
  SimulatorConfig sim;
  sim.axis_error_rate.fill(0);
  sim.start = 1361404800LL * kNsPerSecond + 8 * 3600 * kNsPerSecond;
  return sim;
}

TEST(SimulatorConfounders, AllDefaultsAreTheOldSimulator) {
  SimulatorConfig a = base(), b = base();
  b.scale_skew = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  const auto fa = run(a, 500), fb = run(b, 500);
  for (std::size_t k = 0; k < fa.size(); ++k) {
    ASSERT_EQ(fa[k].frame.set, fb[k].frame.set);
    ASSERT_EQ(fa[k].frame.tmp1, fb[k].frame.tmp1);
  }
}

TEST(SimulatorConfounders, LagKeepsTheTmpReadingAndMovesTheSensor) {
  SimulatorConfig a = base(), b = base();
  b.thermal_lag_s = {900, 0};
  b.quantise = false;
  a.quantise = false;
  const auto fa = run(a), fb = run(b);
  double max_diff = 0;
  for (std::size_t k = 0; k < fa.size(); ++k) {
    EXPECT_NEAR(fa[k].frame.tmp1, fb[k].frame.tmp1, 1e-12);  // the TMP reads the environment
    max_diff = std::max(max_diff, std::abs(fa[k].frame.set[0] - fb[k].frame.set[0]));
    EXPECT_NEAR(fa[k].frame.set[3], fb[k].frame.set[3],
                0.5);  // sensor 2 has no lag (noise differs only by its TMP noise)
  }
  EXPECT_GT(max_diff, 5);  // counts: sensor 1's axes follow a lagged temperature
}

TEST(SimulatorConfounders, SiteFactorScaleSkewAndAccelerometerDrift) {
  SimulatorConfig a = base(), b = base();
  b.site_factor = 1.1;
  b.scale_skew = {{{1.01, 0.002, 0}, {0.002, 0.99, 0}, {0, 0, 1}}};
  b.accelerometer_zero_drift_g_per_c = {1e-3, 0, 0};
  const auto fa = run(a, 2000), fb = run(b, 2000);
  const Vector3 base_field = fa[0].field;
  for (std::size_t k = 0; k < fa.size(); k += 97) {
    const Vector3& f = fa[k].field;
    const double x = base_field[0] + 1.1 * (f[0] - base_field[0]),
                 y = base_field[1] + 1.1 * (f[1] - base_field[1]);
    EXPECT_NEAR(fb[k].field[0], 1.01 * x + 0.002 * y, 1e-9);
    EXPECT_NEAR(fb[k].field[1], 0.002 * x + 0.99 * y, 1e-9);
    EXPECT_NEAR(fb[k].frame.acc[0] - fa[k].frame.acc[0], 1e-3 * (fa[k].frame.tmp1 - 25), 1e-12);
    EXPECT_EQ(fb[k].frame.acc[1], fa[k].frame.acc[1]);
  }
}

TEST(SimulatorConfounders, CloudsCoolTheDaytime) {
  SimulatorConfig a = base(), b = base();
  b.cloud_events_per_day = 6;
  b.cloud_depth_c = 3;
  const auto fa = run(a, 3 * 8640), fb = run(b, 3 * 8640);
  double coolest = 0;
  for (std::size_t k = 0; k < fa.size(); ++k)
    coolest = std::min(coolest, fb[k].frame.tmp1 - fa[k].frame.tmp1);
  EXPECT_LT(coolest, -1);
}

}  // namespace
}  // namespace moura
