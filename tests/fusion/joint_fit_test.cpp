// The joint fit (fusion/joint_fit.hpp): its pieces (polar decomposition, IRLS with outliers, the
// separability verdict) and a calibration test of its uncertainties on seeded campaigns of a
// minute-level forward model of the instrument (docs/architecture.md §4, the model fusion/simulator.cpp runs
// at frame level: the true ΔOFFSET/ΔGAIN/τ/rotation/scale applied at the projection level, then the
// calibrator's inversion with the lab values), across the confounders of issue 16, alone and together,
// winter and summer, quiet and stormy, with AR(1) site noise that lasts hours.
#include "fusion/joint_fit.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <numbers>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "fusion/synthetic_field.hpp"

namespace moura {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

Eigen::Matrix3d expm_cross(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

TEST(JointFitPieces, PolarDecompositionOfAKnownAffine) {
  const Eigen::Matrix3d r = expm_cross(Eigen::Vector3d(0.3, -0.2, 0.9));
  Eigen::Matrix3d s;
  s << 1.02, 0.004, -0.003, 0.004, 0.99, 0.002, -0.003, 0.002, 1.005;
  Eigen::Matrix3d rr, ss;
  polar_decomposition(r * s, rr, ss);
  EXPECT_LT((rr - r).norm(), 1e-12);
  EXPECT_LT((ss - s).norm(), 1e-12);
  EXPECT_NEAR(rr.determinant(), 1, 1e-12);
  // A rotation-only fit of the variations is pulled by the scale (issue 16's 0.57°): the polar factor is not.
  EXPECT_LT(rotation_log(rr * r.transpose()).norm(), 1e-12);
}

TEST(JointFitPieces, HuberIrlsIgnoresOutliers) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 1);
  const int count = 400;
  Eigen::MatrixXd x(count, 2);
  Eigen::VectorXd y(count);
  for (int i = 0; i < count; ++i) {
    x(i, 0) = 1;
    x(i, 1) = i / 40.0;
    y(i) = 2 + 0.5 * x(i, 1) + 0.1 * n(rng);
    if (i % 10 == 0) y(i) += 50;  // 10 % gross outliers
  }
  double scale = 0;
  int iterations = 0;
  const Eigen::VectorXd b = huber_irls(x, y, 1.345, scale, iterations);
  EXPECT_NEAR(b(0), 2, 0.05);
  EXPECT_NEAR(b(1), 0.5, 0.01);
  EXPECT_NEAR(scale, 0.1, 0.03);
  EXPECT_GT(iterations, 2);
}

TEST(JointFitPieces, TQuantile) {
  EXPECT_NEAR(t_quantile_975(5), 2.571, 1e-3);
  EXPECT_NEAR(t_quantile_975(1000), 1.962, 2e-3);
}

// ── The forward model ─────────────────────────────────────────────────────────────────────────────

struct AxisLab {
  const char* name;
  double gain, dgain, tg, offset, toff, doffset;
};
// Table 5.
constexpr std::array<AxisLab, 6> kTable5{{{"X1", 0.910, -0.00370, 25.9, 764, 18.13, -0.0037},
                                          {"Y1", 0.902, -0.00382, 25.9, -1130, 18.13, -0.00450},
                                          {"Z1", 0.832, -0.00384, 25.9, 1582, 18.13, -0.00352},
                                          {"X2", 0.815, -0.00591, 25.6, 1107, 19.21, -0.00200},
                                          {"Y2", 0.807, -0.00621, 25.6, -538, 19.21, -0.00794},
                                          {"Z2", 0.783, -0.00616, 25.6, 1427, 19.21, -0.0379}}};

Eigen::Matrix3d sensor_axes(int s) {
  Eigen::Matrix3d u;
  if (s == 0)
    u << -0.99187, -0.01124, -0.12672, 0.01117, 0.99994, -0.00733, 0.12717, -0.00733, 0.99188;
  else
    u << 0.99526, -0.03066, 0.09226, 0.03094, -0.99981, -0.01955, -0.09229, -0.01954, 0.99554;
  for (int k = 0; k < 3; ++k)
    u.row(k).normalize();
  return u;
}

enum Confounder : unsigned {
  kGain = 1,
  kLag = 2,
  kClouds = 4,
  kSite = 8,
  kScale = 16,
  kAccDrift = 32,
  kSpikes = 64
};

struct Campaign {
  std::uint64_t seed = 1;
  int days = 6;
  bool summer = false, stormy = false;
  unsigned confounders = 0;
  double site_noise_nt = 0.1;      // AR(1), 2 h memory: the station against the observatory
  std::size_t short_min_days = 3;  // JointFitOptions::short_min_days (1: short campaigns are fitted)
};

struct Truth {
  std::array<double, 6> offset_drift{};
  Eigen::Vector3d omega_deg = Eigen::Vector3d::Zero();
  std::array<double, 2> tau{};
  double clock_s = 0;
};

// First-order lag of a series sampled every dt, τ > 0 (exact for piecewise-linear input).
double lag_step(double y, double x0, double x1, double dt, double tau) {
  if (tau <= 0) return x1;
  const double a = std::exp(-dt / tau);
  return a * y + x1 - a * x0 - (x1 - x0) * (tau / dt) * (1 - a);
}

JointFitModel lab_model(const std::array<double, 6>& applied_offset_drift) {
  JointFitModel m;
  for (std::size_t i = 0; i < 6; ++i) {
    const AxisLab& a = kTable5[i];
    JointFitAxisModel& x = m.axis[i];
    x.name = a.name;
    x.gain = a.gain, x.gain_drift_per_c = a.dgain, x.gain_reference_c = a.tg;
    x.offset_nt = a.offset, x.offset_reference_c = a.toff, x.offset_drift_per_c = applied_offset_drift[i];
  }
  m.axes = {sensor_axes(0), sensor_axes(1)};
  return m;
}

// Runs one campaign through the forward model into a JointFit; returns the truth.
Truth run_campaign(const Campaign& cp, JointFit*& fit_out, std::vector<JointFitMinute>* keep = nullptr) {
  std::mt19937_64 rng(cp.seed);
  std::normal_distribution<double> normal(0, 1);
  std::uniform_real_distribution<double> uni(-1, 1);
  const LabUncertainty lab;
  Truth truth;

  // The lab drifts are off the truth by up to 30 %; the true ΔGAIN off the lab's by its Table 5 σ.
  std::array<double, 6> applied{}, true_dgain{};
  for (std::size_t i = 0; i < 6; ++i) {
    truth.offset_drift[i] = kTable5[i].doffset;
    applied[i] = kTable5[i].doffset * (1 + 0.3 * uni(rng));
    true_dgain[i] =
        kTable5[i].dgain + ((cp.confounders & kGain) ? lab.gain_drift_per_c[i] * normal(rng) : 0.0);
  }
  // The configured orientation (azimuth 25°, tilt 2°, −1°) and the truth up to 1° off it.
  const Eigen::Matrix3d m0 = (Eigen::AngleAxisd(25 * kDeg, Eigen::Vector3d::UnitZ()) *
                              Eigen::AngleAxisd(-1 * kDeg, Eigen::Vector3d::UnitY()) *
                              Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d::UnitX()))
                                 .toRotationMatrix();
  Eigen::Vector3d w(uni(rng), uni(rng), uni(rng));
  w = w.normalized() * (0.2 + 0.8 * std::abs(uni(rng))) * kDeg;
  truth.omega_deg = w / kDeg;
  const Eigen::Matrix3d m_true = expm_cross(w) * m0;
  Eigen::Matrix3d k_scale = Eigen::Matrix3d::Identity();
  if (cp.confounders & kScale) {
    Eigen::Matrix3d e;
    e << 0.015 * uni(rng), 0.004 * uni(rng), 0.004 * uni(rng), 0, 0.015 * uni(rng), 0.004 * uni(rng), 0, 0,
        0.015 * uni(rng);
    e(1, 0) = e(0, 1), e(2, 0) = e(0, 2), e(2, 1) = e(1, 2);
    k_scale += e;
  }
  const double site_factor = (cp.confounders & kSite) ? 1 + 0.12 * uni(rng) : 1.0;
  const Eigen::Vector3d site(40 * uni(rng), 40 * uni(rng), 40 * uni(rng));
  for (int s = 0; s < 2; ++s)
    truth.tau[static_cast<std::size_t>(s)] = (cp.confounders & kLag) ? 300 + 600 * uni(rng) : 0.0;
  if ((cp.confounders & kLag) && uni(rng) < -0.3) truth.tau[1] = -truth.tau[1] * 0.5;  // a TMP that lags
  truth.clock_s = 15 * uni(rng);
  Eigen::Vector3d acc_drift = Eigen::Vector3d::Zero();
  if (cp.confounders & kAccDrift)
    acc_drift = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * lab.accelerometer_zero_drift_g_per_c;

  // The observatory's field (minutes) and a storm.
  SyntheticFieldOptions fo;
  fo.seed = cp.seed * 7 + 1;
  fo.noise_nt = 0.05;
  fo.walk_nt_per_sqrt_h = 3;  // irregular activity (pulsations, substorms) of a few nT
  const TimeNs start = 1361404800LL * kNsPerSecond + (cp.summer ? 120LL * kNsPerDay : 0);
  SyntheticStorm storm;
  if (cp.stormy) {
    // In a campaign of fewer than 3 days, late on its last day (17 h of the first day stay clean).
    storm.onset = cp.days >= 3 ? start + 2 * kNsPerDay + 6 * 3600 * kNsPerSecond
                               : start + (cp.days - 1) * kNsPerDay + 18 * 3600 * kNsPerSecond;
    storm.delta_h_min_nt = -120 - 80 * std::abs(uni(rng));
    storm.sc_amplitude_nt = 30;
    fo.storms.push_back(storm);
  }
  SyntheticField field(fo);
  const std::size_t n = static_cast<std::size_t>(cp.days) * 1440;
  // The field on a 10 s grid, to minutes by a Gaussian filter (σ 15 s, ±40 s: the INTERMAGNET filter's
  // width); MOURA's minutes are the same filter on the field at t − clock (the grid interpolated). A clock
  // offset is a shift of the continuous field, not an interpolation between minutes (that would tie the
  // model to one difference formula of the minutes).
  constexpr double kFine = 10;
  const std::vector<FieldSample> fine =
      field.generate(start - 120 * kNsPerSecond, static_cast<TimeNs>(kFine) * kNsPerSecond, 6 * n + 26);
  std::array<double, 9> taps{};
  {
    double sum = 0;
    for (int j = -4; j <= 4; ++j)
      sum += taps[static_cast<std::size_t>(j + 4)] = std::exp(-0.5 * std::pow(kFine * j / 15, 2));
    for (double& v : taps)
      v /= sum;
  }
  const auto minute_of = [&](double tsec) {  // seconds from start
    Eigen::Vector3d out = Eigen::Vector3d::Zero();
    for (int j = -4; j <= 4; ++j) {
      const double x = (tsec + kFine * j + 120) / kFine;
      const auto i0 = static_cast<std::size_t>(std::floor(x));
      const double f = x - std::floor(x);
      const FieldSample &a = fine[i0], &b = fine[i0 + 1];
      out += taps[static_cast<std::size_t>(j + 4)] *
             Eigen::Vector3d((1 - f) * a.x + f * b.x, (1 - f) * a.y + f * b.y, (1 - f) * a.z + f * b.z);
    }
    return out;
  };
  const Eigen::Vector3d main(fo.x0, fo.y0, fo.z0);

  // Temperatures at 10 s steps: a daily cycle, day-to-day changes, clouds.
  const double mean = cp.summer ? 24 : 5, amp = cp.summer ? 9 : 3;
  const double sub = 10;
  struct Cloud {
    double t0, depth, decay;
  };
  std::vector<Cloud> clouds;
  if (cp.confounders & kClouds)
    for (int d = 0; d < cp.days; ++d)
      for (int c = 0; c < 3; ++c)
        clouds.push_back({d * 86400.0 + (9 + 8 * (uni(rng) + 1) / 2) * 3600,
                          (1 + std::abs(uni(rng))) * amp / 3, 1800 + 3600 * std::abs(uni(rng))});
  std::vector<double> day_offset(static_cast<std::size_t>(cp.days + 2));
  for (double& d : day_offset)
    d = 0.3 * amp * normal(rng);
  const auto env = [&](double ts) {
    const double h = std::fmod(ts / 3600, 24);
    const double day = ts / 86400;
    const auto d0 = static_cast<std::size_t>(std::max(0.0, std::floor(day)));
    const double f = day - std::floor(day);
    double t = mean + amp * std::cos(2 * std::numbers::pi * (h - 14) / 24) + day_offset[d0] * (1 - f) +
               day_offset[d0 + 1] * f;
    for (const Cloud& c : clouds)
      if (ts >= c.t0) t -= c.depth * (1 - std::exp(-(ts - c.t0) / 600)) * std::exp(-(ts - c.t0) / c.decay);
    return t;
  };

  const JointFitModel model = lab_model(applied);
  JointFitOptions options;
  options.clock_quantum_s = 0;  // minutes made here, not binned from 1 Hz frames
  options.short_min_days = cp.short_min_days;
  fit_out = new JointFit(model, LabUncertainty{}, options);
  // AR(1) site noise with a 2 h memory, 0.3 nT.
  const double phi = std::exp(-60.0 / 7200);
  Eigen::Vector3d ar = Eigen::Vector3d::Zero();
  std::array<double, 2> tsensor{}, ttmp{};
  // Spun up for 6 h before the campaign, so that the lags are in their steady state at its start.
  double tclock = -6 * 3600.0;
  double prev_env = env(tclock);
  for (std::size_t s = 0; s < 2; ++s)
    tsensor[s] = ttmp[s] = prev_env + (s == 1 ? 0.3 : 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    const double tsec = static_cast<double>(k) * 60;
    // Temperatures up to this minute.
    for (; tclock < tsec - 1e-9; tclock += sub) {
      const double e1 = env(tclock + sub);
      for (std::size_t s = 0; s < 2; ++s) {
        const double tau = truth.tau[s];
        const double off = s == 1 ? 0.3 : 0.0;
        if (tau >= 0) {
          tsensor[s] = lag_step(tsensor[s], prev_env + off, e1 + off, sub, tau);
          ttmp[s] = e1 + off;
        } else {
          ttmp[s] = lag_step(ttmp[s], prev_env + off, e1 + off, sub, -tau);
          tsensor[s] = e1 + off;
        }
      }
      prev_env = e1;
    }
    const TimeNs t = start + static_cast<TimeNs>(k) * 60 * kNsPerSecond;
    // The reference minute at t, and the minute of the field the station saw at t − clock.
    const Eigen::Vector3d bref = minute_of(tsec);
    const Eigen::Vector3d seen = minute_of(tsec - truth.clock_s);
    for (int c = 0; c < 3; ++c)
      ar(c) = phi * ar(c) + cp.site_noise_nt * std::sqrt(1 - phi * phi) * normal(rng);
    const Eigen::Vector3d bsite = seen + site + (site_factor - 1) * (seen - main) + ar;
    const Eigen::Vector3d bbox = m_true.transpose() * (k_scale * bsite);
    JointFitMinute m;
    m.time = t;
    m.reference = bref;
    m.reference_f = bref.norm();
    m.box_to_station = m0;
    for (std::size_t s = 0; s < 2; ++s) {
      const Eigen::Vector3d q = model.axes[s] * bbox;
      for (std::size_t c = 0; c < 3; ++c) {
        const std::size_t i = 3 * s + c;
        const AxisLab& a = kTable5[i];
        const double ts = tsensor[s], tr = ttmp[s] + 0.002 * normal(rng);
        const double mm = a.gain * (1 - true_dgain[i] * (ts - a.tg)) * q(static_cast<Eigen::Index>(c)) -
                          a.offset * (1 - a.doffset * (ts - a.toff)) + 0.1 * normal(rng);
        m.projection[i] =
            (mm + a.offset * (1 - applied[i] * (tr - a.toff))) / (a.gain * (1 - a.dgain * (tr - a.tg)));
        if (s == 0)
          m.tmp1 = tr;
        else
          m.tmp2 = tr;
      }
    }
    if ((cp.confounders & kSpikes) && k % 2000 == 777) m.tmp1 += 25;  // a bad TMP minute
    const double tacc = tsensor[0];
    m.down_box = m_true.transpose() * Eigen::Vector3d::UnitZ() +
                 acc_drift * (tacc - lab.accelerometer_reference_c) +
                 Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * 2e-5;
    if (cp.stormy && t >= storm.onset - 3600 * kNsPerSecond && t < storm.onset + 2 * kNsPerDay)
      m.disturbed = true;
    fit_out->push(m);
    if (keep) keep->push_back(m);
  }
  return truth;
}

struct Tally {
  std::vector<double> z;
  double max_rot_deg = 0;
  void add(double zz) { z.push_back(zz); }
  double within(double k) const {
    if (z.empty()) return 1;
    return static_cast<double>(
               std::count_if(z.begin(), z.end(), [&](double v) { return std::abs(v) <= k; })) /
           static_cast<double>(z.size());
  }
  double rms() const {
    double s = 0;
    for (double v : z)
      s += v * v;
    return z.empty() ? 0 : std::sqrt(s / static_cast<double>(z.size()));
  }
};

// The caller's progress hook (the service's watchdog beat through a long fit): called after every
// Gauss–Newton step of each sensor's fit, so at least as often as the steps the result reports, and it
// changes nothing of the result.
TEST(JointFitProgress, CalledAtEveryStepAndChangesNothing) {
  Campaign cp;
  cp.seed = 7;
  cp.confounders = kGain | kLag | kClouds | kSpikes;
  JointFit* fit = nullptr;
  run_campaign(cp, fit);
  const std::unique_ptr<JointFit> owned(fit);
  const JointFitResult plain = fit->result();
  std::size_t calls = 0;
  const JointFitResult hooked = fit->result([&] { ++calls; });
  std::size_t steps = 0;
  for (std::size_t s = 0; s < 2; ++s) {
    ASSERT_TRUE(plain.sensor[s].valid) << plain.sensor[s].reason;
    steps += static_cast<std::size_t>(hooked.sensor[s].iterations);
    EXPECT_EQ(plain.sensor[s].iterations, hooked.sensor[s].iterations);
    for (std::size_t c = 0; c < 3; ++c) {
      EXPECT_EQ(plain.sensor[s].axes[c].offset_drift_per_c.value,
                hooked.sensor[s].axes[c].offset_drift_per_c.value);
      EXPECT_EQ(plain.sensor[s].axes[c].offset_drift_per_c.sigma,
                hooked.sensor[s].axes[c].offset_drift_per_c.sigma);
    }
    EXPECT_EQ(plain.sensor[s].tau_s.value, hooked.sensor[s].tau_s.value);
  }
  EXPECT_GT(steps, 0u);
  EXPECT_GE(calls, steps);
}

// combine_clocks (docs/joint_fit.md, "The clock"): two clocks whose errors are so correlated that the
// least-variance (GLS) weight of the worse one is negative. GLS would put the clock at
// 2.0 − 0.571·(3.0 − 2.0) = 1.43 s, outside both values, with σ 0.74 s (1/1ᵀV⁻¹1 = 0.54 s²): a precise
// number no sensor says. Kept within [0, 1], the better sensor is taken alone, with its own σ.
TEST(JointFitClock, NegativeGlsWeightGivesAClockBetweenTheSensors) {
  const double sa = 1.0, sb = 2.0, rho = 0.9;
  Eigen::Matrix2d v;
  v << sa * sa, rho * sa * sb, rho * sa * sb, sb * sb;
  ClockCombination how;
  const Uncertain c = combine_clocks({2.0, 3.0}, v, {0.0, 0.0}, true, how);
  EXPECT_LT(how.gls_weight_2, 0);  // the premise: (1 − 1.8)/(1 + 4 − 3.6) = −0.571
  EXPECT_NEAR(how.gls_weight_2, -0.8 / 1.4, 1e-12);
  EXPECT_GE(c.value, 2.0);
  EXPECT_LE(c.value, 3.0);
  EXPECT_DOUBLE_EQ(c.value, 2.0);  // the clipped optimum: sensor 1 alone
  // The variance of the combination actually made (w = 1, 0): sensor 1's, not GLS's 0.54 s².
  const Eigen::Vector2d w(how.weights[0], how.weights[1]);
  EXPECT_GE(c.sigma * c.sigma, w.dot(v * w) * (1 - 1e-12));
  EXPECT_NEAR(c.sigma, 1.0, 1e-12);
  EXPECT_NEAR(how.difference_s.sigma, std::sqrt(1 + 4 - 3.6), 1e-12);  // z 0.85: they agree
  EXPECT_EQ(how.between_sensor_s, 0);
  EXPECT_NE(how.note.find("outside [0, 1]"), std::string::npos) << how.note;
  EXPECT_NE(how.note.find("sensor 1's clock is taken alone"), std::string::npos) << how.note;
  // The same with the sensors swapped: sensor 2 taken alone.
  Eigen::Matrix2d vs;
  vs << sb * sb, rho * sa * sb, rho * sa * sb, sa * sa;
  const Uncertain c2 = combine_clocks({3.0, 2.0}, vs, {0.0, 0.0}, true, how);
  EXPECT_DOUBLE_EQ(c2.value, 2.0);
  EXPECT_NEAR(c2.sigma, 1.0, 1e-12);
  EXPECT_GT(how.gls_weight_2, 1);
}

// The BOU one-day case in numbers (docs/joint_fit.md): sensors at +1.7 and +10.3 s whose errors are 0.98
// correlated, so their difference has a σ of 0.64 s and they differ by 13σ. GLS weights −1.57 on sensor 2
// and says −11.8 ± 2.5 s. Now: each sensor gets the between-sensor σ that the difference shows, the
// weights stay within [0, 1], the note says that they disagree, and the combined ±2σ holds both values.
TEST(JointFitClock, SensorsThatDisagreeAreSaidSoAndWidened) {
  const double sa = 2.7, sb = 3.0, rho = 0.98;
  Eigen::Matrix2d v;
  v << sa * sa, rho * sa * sb, rho * sa * sb, sb * sb;
  ClockCombination how;
  const Uncertain c = combine_clocks({1.7, 10.3}, v, {0.0, 0.0}, true, how);
  EXPECT_LT(how.gls_weight_2, 1);
  EXPECT_GT(how.gls_weight_2, 0);
  EXPECT_GT(c.value, 1.7);
  EXPECT_LT(c.value, 10.3);
  EXPECT_NEAR(how.difference_s.value, -8.6, 1e-12);
  const double var_d = sa * sa + sb * sb - 2 * rho * sa * sb;
  EXPECT_NEAR(how.difference_s.sigma, std::sqrt(var_d), 1e-12);
  EXPECT_NEAR(how.between_sensor_s, std::sqrt((8.6 * 8.6 - var_d) / 2), 1e-12);
  EXPECT_LE(std::abs(c.value - 1.7), 2 * c.sigma);
  EXPECT_LE(std::abs(c.value - 10.3), 2 * c.sigma);
  EXPECT_NEAR(c.sigma, std::hypot(c.statistical, c.systematic), 1e-12);
  EXPECT_GT(c.systematic, how.between_sensor_s * 0.5);  // the between-sensor term is systematic
  EXPECT_NE(how.note.find("disagree"), std::string::npos) << how.note;
}

// Two independent clocks that agree: the plain inverse-variance mean, σ² = 1/(1/σa² + 1/σb²), nothing
// added; a systematic σ common to both is not averaged down.
TEST(JointFitClock, IndependentAgreeingClocksAreTheWeightedMean) {
  Eigen::Matrix2d v;
  v << 1.0, 0.0, 0.0, 4.0;
  ClockCombination how;
  const Uncertain c = combine_clocks({1.0, 1.5}, v, {0.0, 0.0}, true, how);
  EXPECT_NEAR(how.weights[1], 0.2, 1e-12);
  EXPECT_NEAR(c.value, 1.1, 1e-12);
  EXPECT_NEAR(c.sigma, std::sqrt(0.8), 1e-12);
  EXPECT_EQ(how.between_sensor_s, 0);
  EXPECT_EQ(how.note.find("disagree"), std::string::npos) << how.note;
  const Uncertain s = combine_clocks({1.0, 1.5}, v, {0.3, 0.3}, true, how);
  EXPECT_NEAR(s.systematic, 0.3, 1e-12);  // the same rounding in both: it stays whole
  // Not assessed (a short campaign): the value as always, every σ NaN, said in the note.
  const Uncertain n = combine_clocks({1.0, 1.5}, v, {0.0, 0.0}, false, how);
  EXPECT_NEAR(n.value, 1.1, 1e-12);
  EXPECT_TRUE(std::isnan(n.sigma) && std::isnan(how.difference_s.sigma));
  EXPECT_NE(how.note.find("not assessed"), std::string::npos) << how.note;
}

// Two sensor fits of one campaign (seed 105: no confounder, summer, quiet, 5 days) whose clocks' errors are
// 0.86 correlated, sensor 2's σ 1.9× sensor 1's: the least-variance weight of sensor 2 is negative
// (−0.49). Main's combination (GLS, a cross term from the plain day scores) put the clock at −1.947 s,
// outside both sensors' −1.936 and −1.808 s. Now it lies between them, with at least the σ of the sensor
// it takes, and the note says why.
TEST(JointFitClock, TwoSensorFitsWithANegativeGlsWeight) {
  Campaign cp;
  cp.seed = 105;
  cp.days = 5;
  cp.summer = true;
  JointFit* fit = nullptr;
  const Truth truth = run_campaign(cp, fit);
  const std::unique_ptr<JointFit> owned(fit);
  const JointFitResult r = fit->result();
  ASSERT_TRUE(r.sensor[0].valid && r.sensor[1].valid);
  const ClockCombination& how = r.clock_combination;
  const Uncertain &a = r.sensor[0].clock_s, &b = r.sensor[1].clock_s;
  EXPECT_LT(how.gls_weight_2, 0);  // the premise
  EXPECT_GE(r.clock_s.value, std::min(a.value, b.value));
  EXPECT_LE(r.clock_s.value, std::max(a.value, b.value));
  EXPECT_GE(r.clock_s.sigma, std::min(a.sigma, b.sigma) * (1 - 1e-12));
  EXPECT_LT(std::abs(r.clock_s.value - truth.clock_s), 3 * r.clock_s.sigma);
  EXPECT_NE(how.note.find("outside [0, 1]"), std::string::npos) << how.note;
}

// A site whose variation is the observatory's × 1.12 (seed 136: winter, a storm, 6 days, a clock of
// +14.2 s): the station sees (I + G)·B_ref(t − Δt), so the clock's regressor is vᵀ·(I + G)·Ḃ_ref. With
// vᵀ·Ḃ_ref alone (main) each sensor's clock came out × the site factor: sensor 1 +15.94 ± 0.18 s (z 9.8),
// the combined the same. Now +14.39 ± 0.18 s.
TEST(JointFitClock, ASiteFactorDoesNotScaleTheClock) {
  Campaign cp;
  cp.seed = 136;
  cp.days = 6;
  cp.stormy = true;
  cp.confounders = kSite;
  JointFit* fit = nullptr;
  const Truth truth = run_campaign(cp, fit);
  const std::unique_ptr<JointFit> owned(fit);
  const JointFitResult r = fit->result();
  for (std::size_t s = 0; s < 2; ++s) {
    ASSERT_TRUE(r.sensor[s].valid) << r.sensor[s].reason;
    const Uncertain& c = r.sensor[s].clock_s;
    EXPECT_LT(std::abs(c.value - truth.clock_s), 2 * c.sigma) << "sensor " << s + 1 << ": " << c.value;
  }
  EXPECT_LT(std::abs(r.clock_s.value - truth.clock_s), 2 * r.clock_s.sigma) << r.clock_s.value;
  EXPECT_LT(std::abs(r.clock_s.value - truth.clock_s), 0.5);
}

// The window's storage over a month of minutes (the live service's 14-day window): the minutes that
// left it are dropped once they are an eighth of it, so what is stored stays within the window and an
// eighth, and the window is the last 14 days. Before: they were dropped only once they were half of
// what was stored, and a month stored up to twice the window (40 320 minutes, ≈ 10 MB; the soak's VmRSS
// growth over days 14–28, docs/benchmarks.md "Soak").
TEST(JointFitWindow, StoresAtMostTheWindowAndAnEighthOverAMonth) {
  JointFitOptions options;
  options.window_days = 14;
  JointFit fit(lab_model({}), LabUncertainty{}, options);
  const TimeNs start = 1'361'404'800LL * kNsPerSecond;  // 2013-02-21
  const std::size_t window = 14 * 1440, bound = window + window / 8;
  std::size_t most = 0;
  for (std::size_t k = 0; k < 30 * 1440; ++k) {
    JointFitMinute m;
    m.time = start + static_cast<TimeNs>(k) * kNsPerMinute;
    m.projection.fill(static_cast<double>(k));
    fit.push(m);
    most = std::max(most, fit.stored());
    ASSERT_LE(fit.stored(), bound) << "minute " << k;
  }
  EXPECT_GT(most, window);  // it did drop some, not keep the window alone
  const std::span<const JointFitMinute> w = fit.window();
  ASSERT_EQ(w.size(), window);
  EXPECT_EQ(w.front().time, start + static_cast<TimeNs>(30 * 1440 - window) * kNsPerMinute);
  EXPECT_EQ(w.back().projection[0], 30 * 1440 - 1);
  for (std::size_t i = 1; i < w.size(); ++i)
    ASSERT_EQ(w[i].time - w[i - 1].time, kNsPerMinute) << i;
}

TEST(JointFitCoverage, FiftyCampaignsAcrossTheConfounders) {
  const std::vector<std::pair<std::string, unsigned>> groups{
      {"ideal", 0},
      {"gain", kGain},
      {"lag", kLag},
      {"clouds", kClouds},
      {"site", kSite},
      {"scale", kScale},
      {"acc drift", kAccDrift},
      {"all", kGain | kLag | kClouds | kSite | kScale | kAccDrift | kSpikes}};
  std::map<std::string, Tally> offset, angle, tau, clock;
  Tally all_offset, all_angle, all_clock, sensor_clock;
  double max_rot = 0, max_clock_err = 0;
  int outside = 0;      // combined clocks outside both sensors' values
  int gls_outside = 0;  // least-variance weights outside [0, 1]
  int widened = 0;      // a between-sensor σ added
  Tally diff;           // the sensors' clock difference against its σ
  std::uint64_t seed = 100;
  int campaigns = 0;
  for (const auto& [name, conf] : groups)
    for (int season = 0; season < 2; ++season)
      for (int storm = 0; storm < 2; ++storm)
        for (int rep = 0; rep < 2; ++rep) {
          Campaign cp;
          cp.seed = ++seed;
          cp.days = 5 + static_cast<int>(seed % 3);
          cp.summer = season == 1;
          cp.stormy = storm == 1;
          cp.confounders = conf;
          JointFit* fit = nullptr;
          const Truth truth = run_campaign(cp, fit);
          const JointFitResult r = fit->result();
          delete fit;
          ++campaigns;
          for (std::size_t s = 0; s < 2; ++s) {
            const JointFitSensorResult& sr = r.sensor[s];
            ASSERT_TRUE(sr.valid) << name << " seed " << cp.seed << ": " << sr.reason;
            for (std::size_t c = 0; c < 3; ++c) {
              const Uncertain& u = sr.axes[c].offset_drift_per_c;
              const double z = (u.value - truth.offset_drift[3 * s + c]) / u.sigma;
              offset[name].add(z);
              all_offset.add(z);
              const Uncertain& a = sr.angle_deg[c];
              const double za = (a.value - truth.omega_deg(static_cast<Eigen::Index>(c))) / a.sigma;
              angle[name].add(za);
              all_angle.add(za);
            }
            if (std::getenv("JF_PRINT"))
              std::printf(
                  "%s seed %llu s%zu %s%s days %d: z %+.2f %+.2f %+.2f sig %.3f %.3f %.3f (stat %.3f %.3f "
                  "%.3f) grav %.3f\n",
                  name.c_str(), (unsigned long long)cp.seed, s, cp.summer ? "summer" : "winter",
                  cp.stormy ? " stormy" : "", cp.days,
                  (sr.angle_deg[0].value - truth.omega_deg(0)) / sr.angle_deg[0].sigma,
                  (sr.angle_deg[1].value - truth.omega_deg(1)) / sr.angle_deg[1].sigma,
                  (sr.angle_deg[2].value - truth.omega_deg(2)) / sr.angle_deg[2].sigma, sr.angle_deg[0].sigma,
                  sr.angle_deg[1].sigma, sr.angle_deg[2].sigma, sr.angle_deg[0].statistical,
                  sr.angle_deg[1].statistical, sr.angle_deg[2].statistical, sr.gravity_sigma_deg);
            Eigen::Vector3d est(sr.angle_deg[0].value, sr.angle_deg[1].value, sr.angle_deg[2].value);
            const double err = (est - truth.omega_deg).norm();
            angle[name].max_rot_deg = std::max(angle[name].max_rot_deg, err);
            max_rot = std::max(max_rot, err);
            tau[name].add((sr.tau_s.value - truth.tau[s]) / sr.tau_s.sigma);
            sensor_clock.add((sr.clock_s.value - truth.clock_s) / sr.clock_s.sigma);
          }
          const double zc = (r.clock_s.value - truth.clock_s) / r.clock_s.sigma;
          clock[name].add(zc);
          all_clock.add(zc);
          max_clock_err = std::max(max_clock_err, std::abs(r.clock_s.value - truth.clock_s));
          const double ca = r.sensor[0].clock_s.value, cb = r.sensor[1].clock_s.value;
          const bool out =
              r.clock_s.value < std::min(ca, cb) - 1e-9 || r.clock_s.value > std::max(ca, cb) + 1e-9;
          outside += out ? 1 : 0;
          const ClockCombination& cc = r.clock_combination;
          const double zd = cc.difference_s.value / cc.difference_s.sigma;
          diff.add(zd);
          gls_outside += cc.gls_weight_2 < 0 || cc.gls_weight_2 > 1 ? 1 : 0;
          widened += cc.between_sensor_s > 0 ? 1 : 0;
          if (std::getenv("JF_CLOCK"))
            std::printf(
                "clock %s seed %llu: truth %+.3f s1 %+.3f ± %.3f s2 %+.3f ± %.3f comb %+.3f ± %.3f (z %+.2f) "
                "gls w2 %+.2f ρ %.3f d %+.3f ± %.3f (z %+.2f) extra %.3f%s\n",
                name.c_str(), (unsigned long long)cp.seed, truth.clock_s, ca, r.sensor[0].clock_s.sigma, cb,
                r.sensor[1].clock_s.sigma, r.clock_s.value, r.clock_s.sigma, zc, cc.gls_weight_2,
                cc.correlation, cc.difference_s.value, cc.difference_s.sigma, zd, cc.between_sensor_s,
                out ? " OUTSIDE" : "");
        }
  std::printf("%-10s | ΔOFFSET 2σ 3σ rms z | angles 2σ 3σ rms z max err° | τ 2σ rms z | clock 2σ 3σ rms z\n",
              "group");
  for (const auto& [name, conf] : groups)
    std::printf("%-10s | %5.3f %5.3f %5.2f | %5.3f %5.3f %5.2f %6.3f | %5.3f %5.2f | %5.3f %5.3f %5.2f\n",
                name.c_str(), offset[name].within(2), offset[name].within(3), offset[name].rms(),
                angle[name].within(2), angle[name].within(3), angle[name].rms(), angle[name].max_rot_deg,
                tau[name].within(2), tau[name].rms(), clock[name].within(2), clock[name].within(3),
                clock[name].rms());
  std::printf(
      "%-10s | %5.3f %5.3f %5.2f | %5.3f %5.3f %5.2f %6.3f |              | %5.3f %5.3f %5.2f   (%d "
      "campaigns)\n",
      "total", all_offset.within(2), all_offset.within(3), all_offset.rms(), all_angle.within(2),
      all_angle.within(3), all_angle.rms(), max_rot, all_clock.within(2), all_clock.within(3),
      all_clock.rms(), campaigns);
  std::printf(
      "clock: combined 2σ %.3f 3σ %.3f rms z %.2f, max error %.2f s, outside both sensors in %d of %d; "
      "each sensor's 2σ %.3f 3σ %.3f rms z %.2f\n",
      all_clock.within(2), all_clock.within(3), all_clock.rms(), max_clock_err, outside, campaigns,
      sensor_clock.within(2), sensor_clock.within(3), sensor_clock.rms());
  std::printf(
      "clock: GLS weights outside [0, 1] in %d of %d; the difference within 2σ %.3f, 3σ %.3f, rms z %.2f; "
      "a between-sensor σ added in %d\n",
      gls_outside, campaigns, diff.within(2), diff.within(3), diff.rms(), widened);
  EXPECT_GE(campaigns, 50);
  EXPECT_GE(all_offset.within(2), 0.90);
  EXPECT_GE(all_offset.within(3), 0.99);
  EXPECT_GE(all_offset.rms(), 0.5);
  EXPECT_GE(all_angle.within(2), 0.90);
  EXPECT_GE(all_angle.rms(), 0.5);
  EXPECT_GE(all_angle.within(3), 0.99);
  // The combined clock: never outside both sensors' values (main's GLS: 2 of 64), and its coverage not
  // below what is reached (main: 2σ 0.875, 3σ 0.922, rms z 1.75, max error 1.74 s; with the combination
  // kept within [0, 1] 0.891 / 0.938 / 1.69; with the clock's regressor vᵀ·(I + G)·Ḃ 0.922 / 0.953 / 1.10,
  // max error 0.94 s: docs/joint_fit.md "The clock"); the sensors' difference against its σ is calibrated
  // (2σ 0.938, 3σ 1.000, rms z 1.02).
  EXPECT_EQ(outside, 0);
  EXPECT_GE(all_clock.within(2), 0.92);
  EXPECT_GE(all_clock.within(3), 0.95);
  EXPECT_LT(max_clock_err, 1.0);
  EXPECT_GE(all_clock.rms(), 0.5);
  EXPECT_GE(diff.within(3), 0.95);
  // Not yet the goal (every rotation within 0.1°): measured 0.52° on these campaigns
  // (docs/joint_fit.md, the site noise's limit); this bar keeps what is reached from regressing.
  EXPECT_LT(max_rot, 0.8);
}

// Short campaigns (1–2 days: fewer than the 3 days daily clusters need), the same groups of confounders,
// fitted with the statistical σ from hourly blocks (HAC): the adopted ΔOFFSET must be as honest as in a
// week (docs/joint_fit.md, "Short campaigns").
TEST(JointFitCoverage, ShortCampaignsAcrossTheConfounders) {
  const std::vector<std::pair<std::string, unsigned>> groups{
      {"ideal", 0},
      {"gain", kGain},
      {"lag", kLag},
      {"clouds", kClouds},
      {"site", kSite},
      {"scale", kScale},
      {"acc drift", kAccDrift},
      {"all", kGain | kLag | kClouds | kSite | kScale | kAccDrift | kSpikes}};
  std::map<std::string, Tally> offset, angle;
  Tally all_offset, all_angle, all_clock;
  std::uint64_t seed = 300;
  int campaigns = 0, outside = 0;
  double max_clock_err = 0, max_sensor_clock_err = 0;
  for (const auto& [name, conf] : groups)
    for (int season = 0; season < 2; ++season)
      for (int storm = 0; storm < 2; ++storm)
        for (int rep = 0; rep < 2; ++rep) {
          Campaign cp;
          cp.seed = ++seed;
          cp.days = 1 + rep;
          cp.summer = season == 1;
          cp.stormy = storm == 1;
          cp.confounders = conf;
          cp.short_min_days = 1;
          JointFit* fit = nullptr;
          const Truth truth = run_campaign(cp, fit);
          const JointFitResult r = fit->result();
          delete fit;
          ++campaigns;
          for (std::size_t s = 0; s < 2; ++s) {
            const JointFitSensorResult& sr = r.sensor[s];
            ASSERT_TRUE(sr.valid) << name << " seed " << cp.seed << ": " << sr.reason;
            EXPECT_TRUE(sr.short_campaign);
            for (std::size_t c = 0; c < 3; ++c) {
              const Uncertain& u = sr.axes[c].offset_drift_per_c;
              EXPECT_NEAR(u.sigma, std::hypot(u.statistical, u.systematic), 1e-12 * u.sigma);
              EXPECT_GT(u.systematic, 0);
              const double z = (u.value - truth.offset_drift[3 * s + c]) / u.sigma;
              offset[name].add(z);
              all_offset.add(z);
              // Not assessed over a short span (σ NaN); the table shows why, from the covariance kept.
              const Uncertain& a = sr.angle_deg[c];
              EXPECT_TRUE(std::isnan(a.sigma));
              const double sa = std::sqrt(sr.angle_covariance_rad2(static_cast<Eigen::Index>(c),
                                                                   static_cast<Eigen::Index>(c))) /
                                kDeg;
              const double za = (a.value - truth.omega_deg(static_cast<Eigen::Index>(c))) / sa;
              angle[name].add(za);
              all_angle.add(za);
            }
            EXPECT_TRUE(std::isnan(sr.clock_s.sigma));
            const double sc = std::sqrt(sr.covariance(21, 21));  // the clock's
            all_clock.add((sr.clock_s.value - truth.clock_s) / sc);
            max_sensor_clock_err = std::max(max_sensor_clock_err, std::abs(sr.clock_s.value - truth.clock_s));
          }
          const double ca = r.sensor[0].clock_s.value, cb = r.sensor[1].clock_s.value;
          outside += r.clock_s.value < std::min(ca, cb) - 1e-9 || r.clock_s.value > std::max(ca, cb) + 1e-9;
          max_clock_err = std::max(max_clock_err, std::abs(r.clock_s.value - truth.clock_s));
        }
  std::printf("%-10s | ΔOFFSET 2σ 3σ rms z | angles (not assessed) 2σ 3σ rms z\n", "group");
  for (const auto& [name, conf] : groups)
    std::printf("%-10s | %5.3f %5.3f %5.2f | %5.3f %5.3f %5.2f\n", name.c_str(), offset[name].within(2),
                offset[name].within(3), offset[name].rms(), angle[name].within(2), angle[name].within(3),
                angle[name].rms());
  std::printf(
      "%-10s | %5.3f %5.3f %5.2f | %5.3f %5.3f %5.2f | clock (not assessed) 2σ %5.3f rms z %5.2f (%d "
      "campaigns)\n",
      "total", all_offset.within(2), all_offset.within(3), all_offset.rms(), all_angle.within(2),
      all_angle.within(3), all_angle.rms(), all_clock.within(2), all_clock.rms(), campaigns);
  std::printf(
      "clock (not assessed): max error of a sensor's %.2f s, of the combined %.2f s; the combined "
      "outside both sensors in %d of %d\n",
      max_sensor_clock_err, max_clock_err, outside, campaigns);
  EXPECT_EQ(outside, 0);  // main's GLS: 3 of 64, the combined clock up to 7.40 s off
  EXPECT_GE(campaigns, 32);
  EXPECT_GE(all_offset.within(2), 0.90);
  EXPECT_GE(all_offset.within(3), 0.99);
  EXPECT_GE(all_offset.rms(), 0.5);
}

}  // namespace
}  // namespace moura
namespace moura {
namespace {
TEST(JointFitDebug, One) {
  if (!std::getenv("JF_DEBUG")) GTEST_SKIP();
  Campaign cp;
  cp.seed = std::strtoull(std::getenv("JF_DEBUG"), nullptr, 10);
  cp.confounders = std::getenv("JF_CONF") ? static_cast<unsigned>(std::atoi(std::getenv("JF_CONF"))) : 0;
  cp.summer = std::getenv("JF_SUMMER") != nullptr;
  if (std::getenv("JF_NOISE")) cp.site_noise_nt = std::atof(std::getenv("JF_NOISE"));
  JointFit* fit = nullptr;
  const Truth truth = run_campaign(cp, fit);
  const JointFitResult r = fit->result();
  delete fit;
  for (std::size_t s = 0; s < 2; ++s) {
    const JointFitSensorResult& sr = r.sensor[s];
    std::printf("sensor %zu it %d conv %d n %zu days %zu grav σ %.3f° span %.2f\n", s, sr.iterations,
                sr.converged, sr.n, sr.days, sr.gravity_sigma_deg, sr.temperature_span_c);
    for (int c = 0; c < 3; ++c)
      std::printf("  angle %d: %.4f ± %.4f (stat %.4f sys %.4f) truth %.4f\n", c, sr.angle_deg[c].value,
                  sr.angle_deg[c].sigma, sr.angle_deg[c].statistical, sr.angle_deg[c].systematic,
                  truth.omega_deg(c));
    for (int c = 0; c < 3; ++c) {
      const auto& a = sr.axes[c];
      std::printf(
          "  %s dOFF %.6f ± %.6f (%.6f %.6f) truth %.6f | dG %.6f ± %.6f | κ %.3f ± %.3f | ρ %.4f scale %.3f "
          "rms %.2f→%.2f\n",
          a.axis.c_str(), a.offset_drift_per_c.value, a.offset_drift_per_c.sigma,
          a.offset_drift_per_c.statistical, a.offset_drift_per_c.systematic, truth.offset_drift[3 * s + c],
          a.gain_drift_per_c.value, a.gain_drift_per_c.sigma, a.thermal_nt_per_c.value,
          a.thermal_nt_per_c.sigma, a.offset_gain_correlation, a.scale_nt, a.rms_before_nt, a.rms_after_nt);
    }
    std::printf("  tau %.1f ± %.1f truth %.1f clock %.2f ± %.2f truth %.2f\n", sr.tau_s.value, sr.tau_s.sigma,
                truth.tau[s], sr.clock_s.value, sr.clock_s.sigma, truth.clock_s);
    std::printf("  E diag %.5f %.5f %.5f\n", sr.scale_skew(0, 0), sr.scale_skew(1, 1), sr.scale_skew(2, 2));
    for (const auto& n : sr.notes)
      std::printf("  note: %s\n", n.c_str());
  }
}
}  // namespace
}  // namespace moura
