// The box-to-station rotation from field variations and gravity: recovered on the Halloween storm
// day, and warned about when the variations leave a rotation unobservable.
#include "fusion/rotation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "fusion/synthetic_field.hpp"
#include "intermagnet/iaga2002.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

double angle_between_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() / kDeg;
}

struct Campaign {
  Eigen::Matrix3d truth = rotation_zyx(2.0 * kDeg, -1.5 * kDeg, 10.0 * kDeg);
  double field_noise_nt = 0.3;
  double gravity_noise = 1e-3;  // per sample, g
  bool gravity = true;
};

RotationResult run(const std::vector<Eigen::Vector3d>& station, const Campaign& s, RotationOptions o = {}) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n;
  RotationEstimator e(o);
  for (const Eigen::Vector3d& q : station) {
    const Eigen::Vector3d noise(n(rng), n(rng), n(rng));
    e.push_field(s.truth.transpose() * q + s.field_noise_nt * noise, q);
    if (s.gravity) {
      const Eigen::Vector3d gn(n(rng), n(rng), n(rng));
      e.push_gravity(s.truth.transpose() * Eigen::Vector3d::UnitZ() + s.gravity_noise * gn);
    }
  }
  return e.result();
}

TEST(Rotation, RecoversTheBoxRotationOnTheHalloweenDay) {
  MOURA_REQUIRE_SHARED();
  iaga::File f;
  ASSERT_TRUE(iaga::read_file(test::iaga_data("esk20031029dmin.min").string(), f));
  std::vector<Eigen::Vector3d> station;
  for (const iaga::Record& r : f.records)
    station.emplace_back(r.value[0], r.value[1], r.value[2]);
  for (bool gravity : {false, true}) {
    Campaign s;
    s.gravity = gravity;
    const RotationResult r = run(station, s);
    ASSERT_TRUE(r.valid) << r.reason;
    const double err = angle_between_deg(r.box_to_station, s.truth);
    std::printf(
        "ESK 2003-10-29, %s gravity: error %.4f deg; sigma (N, E, D) %.4f %.4f %.4f deg; roll %.3f pitch "
        "%.3f yaw %.3f; residual %.2f nT%s%s\n",
        gravity ? "with" : "without", err, r.sigma_deg(0), r.sigma_deg(1), r.sigma_deg(2), r.roll_deg,
        r.pitch_deg, r.yaw_deg, r.residual_rms_nt, r.ill_conditioned ? "; warning: " : "", r.warning.c_str());
    EXPECT_LT(err, 0.02);
    EXPECT_LT(err, 4 * r.sigma_deg.maxCoeff());
    EXPECT_NEAR(r.yaw_deg, 10.0, 0.02);
    EXPECT_NEAR(r.residual_rms_nt, s.field_noise_nt, 0.05);
    EXPECT_FALSE(r.ill_conditioned);
  }
}

TEST(Rotation, AQuietDaysVariationsNeedGravity) {
  // Variations along north only (a caricature of Sq in X): a rotation about north is unobservable.
  std::vector<Eigen::Vector3d> station;
  for (int k = 0; k < 1440; ++k)
    station.emplace_back(27000 + 30 * std::sin(2 * std::numbers::pi * k / 1440), -500, 35000);
  Campaign s;
  s.gravity = false;
  const RotationResult without = run(station, s);
  ASSERT_TRUE(without.valid);
  EXPECT_TRUE(without.ill_conditioned);
  EXPECT_NE(without.warning.find("about (1.00, 0.00, 0.00)"), std::string::npos) << without.warning;
  std::printf("north-only variations, no gravity: %s\n", without.warning.c_str());
  s.gravity = true;
  const RotationResult with = run(station, s);
  ASSERT_TRUE(with.valid);
  EXPECT_FALSE(with.ill_conditioned) << with.warning;
  const double err = angle_between_deg(with.box_to_station, s.truth);
  std::printf("north-only variations with gravity: error %.4f deg, sigma %.4f %.4f %.4f deg\n", err,
              with.sigma_deg(0), with.sigma_deg(1), with.sigma_deg(2));
  EXPECT_LT(err, 3 * with.sigma_deg.maxCoeff() + 0.01);
}

TEST(Rotation, VariationsAlongBLeaveARotationAboutBUnobservable) {
  // A field that changes only in magnitude (variations along B): warned, with the axis along B.
  const Eigen::Vector3d b = Eigen::Vector3d(27000, -500, 35000).normalized();
  std::vector<Eigen::Vector3d> station;
  for (int k = 0; k < 600; ++k)
    station.push_back(b * (44000 + 50 * std::sin(k * 0.05)));
  Campaign s;
  s.gravity = false;
  const RotationResult r = run(station, s);
  ASSERT_TRUE(r.valid);
  EXPECT_TRUE(r.ill_conditioned);
  std::printf("variations along B: %s\n", r.warning.c_str());
}

TEST(Rotation, DeclinesWithTooFewSamples) {
  RotationEstimator e;
  e.push_field(Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 2, 3));
  const RotationResult r = e.result();
  EXPECT_FALSE(r.valid);
  EXPECT_FALSE(r.reason.empty());
}

TEST(Rotation, EulerAnglesRoundTrip) {
  const Eigen::Matrix3d r = rotation_zyx(0.1, -0.2, 0.3);
  const Eigen::Vector3d a = euler_zyx(r);
  EXPECT_NEAR(a(0), 0.1, 1e-12);
  EXPECT_NEAR(a(1), -0.2, 1e-12);
  EXPECT_NEAR(a(2), 0.3, 1e-12);
}

}  // namespace
}  // namespace moura
