// simulate → calibrate gives back the field within the noise (issue 3): the simulator's frames go
// through their CSV text, the frame check and the calibrator, exactly as `moura calibrate` does.
// The figures are printed (and stated in docs/instrument.md).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>

#include "fusion/calibrator.hpp"
#include "fusion/frame_check.hpp"
#include "fusion/instrument_fixture.hpp"
#include "fusion/instrument_model.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"

namespace moura {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

struct Stat {
  double sum = 0, sum2 = 0, max = 0;
  std::size_t n = 0;
  void add(double v) {
    sum += v;
    sum2 += v * v;
    max = std::max(max, std::abs(v));
    ++n;
  }
  double mean() const { return n ? sum / static_cast<double>(n) : NAN; }
  double sd() const {
    return n ? std::sqrt(std::max(0.0, sum2 / static_cast<double>(n) - mean() * mean())) : NAN;
  }
};

struct Residuals {
  std::array<std::array<Stat, 3>, 2> b;  // calibrated − true, per sensor and component
  std::array<Stat, 3> gradient;
  std::size_t frames = 0, coil_frames = 0, suppressed_frames = 0;
};

SimulatorConfig quiet_simulator() {
  SimulatorConfig s;
  s.axis_error_rate.fill(0);
  s.accelerometer_noise_g = 0;
  s.temperature.mean_c = 5;
  s.temperature.amplitude_c = 20;  // −15 … 25 °C over the day: the drifts of Table 5 matter
  s.bridge_offset_counts = {12, -8, 5, -15, 9, -3};
  return s;
}

Residuals run(const InstrumentConfig& truth, const InstrumentConfig& calibration, const SimulatorConfig& sim,
              const std::function<Vector3(TimeNs)>& field, int frames, TimeNs step = 4 * kNsPerSecond) {
  Simulator simulator(truth, sim);
  FrameChecker checker(calibration);
  const Calibrator calibrator(calibration);
  Residuals r;
  std::string text;
  for (int k = 0; k < frames; ++k) {
    const TimeNs t = sim.start + k * step;
    const SimulatedFrame sf = simulator.next(t, field(t));
    text.clear();
    simulator.append_lines(text, sf);
    text.pop_back();
    RawFrame f;
    const auto e = parse_raw_frame(text, f);
    EXPECT_FALSE(e) << e->field << ": " << e->reason;
    if (e) continue;
    const FrameVerdict v = checker.push(f);
    if (v.drop != FrameDrop::none) continue;
    const CalibratedSample c = calibrator.calibrate(f, v.suppressed | v.saturated, v.flags);
    ++r.frames;
    if (v.flags & (0x3Fu << sample_flag::kCoilActiveShift)) ++r.coil_frames;
    if (v.suppressed | v.saturated) ++r.suppressed_frames;
    for (std::size_t s = 0; s < 2; ++s)
      for (std::size_t i = 0; i < 3; ++i)
        if (std::isfinite(c.b[s][i])) r.b[s][i].add(c.b[s][i] - sf.field[i]);
    for (std::size_t i = 0; i < 3; ++i)
      if (std::isfinite(c.gradient[i])) r.gradient[i].add(c.gradient[i]);
  }
  return r;
}

void report(const char* what, const Residuals& r) {
  std::printf("%s: %zu frames (%zu with a coil on, %zu with an axis suppressed)\n", what, r.frames,
              r.coil_frames, r.suppressed_frames);
  for (int s = 0; s < 2; ++s)
    for (int i = 0; i < 3; ++i) {
      const Stat& st = r.b[static_cast<std::size_t>(s)][static_cast<std::size_t>(i)];
      std::printf("  sensor %d %c: mean %+.3f nT, sd %.3f nT, max %.3f nT\n", s + 1, "NED"[i], st.mean(),
                  st.sd(), st.max);
    }
  for (int i = 0; i < 3; ++i)
    std::printf("  gradient %c: mean %+.3f nT/m, sd %.3f nT/m\n", "NED"[i],
                r.gradient[static_cast<std::size_t>(i)].mean(), r.gradient[static_cast<std::size_t>(i)].sd());
}

// Within the noise: Table 2's 0.85 nT/√Hz at 1 Hz is σ = 0.6 nT per m_i, the ADC's count adds 0.45 nT,
// divided by gains of 0.78–0.91 and mixed by the geometry: about 1–1.3 nT per component.
void expect_within_noise(const Residuals& r, double sd_limit = 1.6) {
  for (std::size_t s = 0; s < 2; ++s)
    for (std::size_t i = 0; i < 3; ++i) {
      const Stat& st = r.b[s][i];
      ASSERT_GT(st.n, 1000u);
      EXPECT_LT(std::abs(st.mean()), 0.15) << "sensor " << s + 1 << " component " << i;
      EXPECT_LT(st.sd(), sd_limit) << "sensor " << s + 1 << " component " << i;
      EXPECT_LT(st.max, 7 * sd_limit) << "sensor " << s + 1 << " component " << i;
    }
}

Vector3 quiet_day(TimeNs t) {
  return synthetic_field(SyntheticFieldConfig{}, t);
}

TEST(CalibrationRoundTrip, LevelBoxGivesTheFieldBackWithinTheNoise) {
  const InstrumentConfig qm = test::paper_instrument();
  const Residuals r = run(qm, qm, quiet_simulator(), quiet_day, 21600);
  report("level, paper instrument, −15…25 °C", r);
  expect_within_noise(r);
  EXPECT_EQ(r.suppressed_frames, 0u);  // no false suppression on clean frames
  EXPECT_EQ(r.coil_frames, 0u);
}

TEST(CalibrationRoundTrip, TiltedBoxGivesTheFieldBackThroughTheAccelerometer) {
  InstrumentConfig qm = test::paper_instrument();
  qm.orientation.azimuth_deg = 40;
  SimulatorConfig sim = quiet_simulator();
  sim.alpha_deg = 12;
  sim.beta_deg = -7;
  for (auto fit : {TiltConfig::Fit::linear, TiltConfig::Fit::polynomial}) {
    qm.tilt.fit = fit;
    const Residuals r = run(qm, qm, sim, quiet_day, 21600);
    report(fit == TiltConfig::Fit::linear ? "tilted 12°, −7°, azimuth 40°, Eqs. 14–15"
                                          : "tilted 12°, −7°, azimuth 40°, Eqs. 16–17",
           r);
    expect_within_noise(r);
  }
}

TEST(CalibrationRoundTrip, CoilsExtendTheRangeBeyondSixtyFiveMicrotesla) {
  const InstrumentConfig qm = test::paper_instrument();
  // 90–120 µT on the axes: beyond the nominal ±65 µT, within the extended ±130 µT (Table 2).
  const auto strong = [](TimeNs t) {
    Vector3 b = quiet_day(t);
    b[0] += 95000;
    b[1] -= 90000;
    b[2] += 70000;
    return b;
  };
  const Residuals r = run(qm, qm, quiet_simulator(), strong, 21600);
  report("coils on, |B| ≈ 175 µT", r);
  EXPECT_EQ(r.coil_frames, r.frames);
  expect_within_noise(r);
}

TEST(CalibrationRoundTrip, ExplicitMatricesAndFixedTiltGiveTheFieldBack) {
  InstrumentConfig c = test::paper_instrument();
  const Eigen::Matrix3d m1 = sensor_axes(c.sensor[0].geometry), m2 = sensor_axes(c.sensor[1].geometry);
  c.sensor[0].geometry.kind = c.sensor[1].geometry.kind = AxisGeometry::Kind::matrix;
  c.sensor[0].geometry.axes = from_eigen(m1);
  c.sensor[1].geometry.axes = from_eigen(m2);
  c.tilt = TiltConfig{};  // fixed, no accelerometer model at all
  c.tilt.mode = TiltConfig::Mode::fixed;
  c.tilt.alpha_deg = 3;
  c.tilt.beta_deg = -2;
  c.orientation.kind = OrientationConfig::Kind::matrix;
  c.orientation.box_to_station = from_eigen((Eigen::AngleAxisd(-25 * kDeg, Eigen::Vector3d::UnitZ()) *
                                             Eigen::AngleAxisd(-2 * kDeg, Eigen::Vector3d::UnitY()) *
                                             Eigen::AngleAxisd(3 * kDeg, Eigen::Vector3d::UnitX()))
                                                .toRotationMatrix());
  const Residuals r = run(c, c, quiet_simulator(), quiet_day, 21600);
  report("explicit axes and box-to-station matrices, fixed tilt", r);
  expect_within_noise(r);
}

TEST(CalibrationRoundTrip, GradientOfAUniformFieldIsZeroWithinTheNoise) {
  const InstrumentConfig qm = test::paper_instrument();
  const Residuals r = run(qm, qm, quiet_simulator(), quiet_day, 21600);
  for (std::size_t i = 0; i < 3; ++i) {
    const Stat& g = r.gradient[i];
    const double expected_sd =
        std::hypot(r.b[0][i].sd(), r.b[1][i].sd()) / qm.gradiometer_baseline_m;  // independent noises
    EXPECT_LT(std::abs(g.mean()), 1.5) << "component " << i;                     // nT/m; σ/√n ≈ 0.12
    EXPECT_NEAR(g.sd(), expected_sd, 0.2 * expected_sd) << "component " << i;
  }
}

// The round trip can fail: a true instrument whose X1 offset differs by 30 nT from the calibration is
// 30 nT / GAIN off along X1's direction (what the offset-drift estimators of later issues must find).
TEST(CalibrationRoundTrip, AnOffsetTheCalibrationDoesNotKnowShowsUp) {
  const InstrumentConfig cal = test::paper_instrument();
  InstrumentConfig truth = cal;
  truth.sensor[0].axis[0].offset_nt += 30;
  SimulatorConfig sim = quiet_simulator();
  sim.temperature.amplitude_c = 0;
  sim.temperature.mean_c = cal.sensor[0].offset_reference_temperature_c;  // ΔOFFSET plays no part
  const Residuals r = run(truth, cal, sim, quiet_day, 4000);
  // X1 is reversed (erratum 6) and the box is level with azimuth 0: north sees +30/0.910 nT.
  EXPECT_NEAR(r.b[0][0].mean(), 30 / 0.910, 1.5);
  EXPECT_LT(std::abs(r.b[1][0].mean()), 0.2);  // sensor 2 is not affected
}

TEST(AxisGeometry, Table7SignsMakeX1AndY1OppositeToX2AndY2) {
  const InstrumentConfig qm = test::paper_instrument();
  const Eigen::Matrix3d u1 = sensor_axes(qm.sensor[0].geometry), u2 = sensor_axes(qm.sensor[1].geometry);
  // X1 · X2 and Z1 · Z2 are cos(7.3° + 5.3°) apart from ∓1: the two sensors' XZ planes turn opposite ways.
  EXPECT_LT(u1.row(0).dot(u2.row(0)), -0.97);  // X1 · X2
  EXPECT_LT(u1.row(1).dot(u2.row(1)), -0.99);  // Y1 · Y2
  EXPECT_GT(u1.row(2).dot(u2.row(2)), 0.97);   // Z1 · Z2
  // Each axis's projection on a plane is turned by that plane's δ (Eq. 4).
  EXPECT_NEAR(std::atan2(-u1(0, 1), -u1(0, 0)) / kDeg, -0.64, 1e-9);  // X1 (reversed) in XY
  EXPECT_NEAR(std::atan2(-u1(0, 2), -u1(0, 0)) / kDeg, -7.3, 1e-9);   // X1 in XZ
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(u1.row(k).norm(), 1, 1e-12);
}

}  // namespace
}  // namespace moura
