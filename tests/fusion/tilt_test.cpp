// Table 8's accelerometer rows through Eq. 9 and Eqs. 14–17 (erratum 7: about 1.5°), and the inverse
// the simulator uses.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fusion/instrument_fixture.hpp"
#include "fusion/instrument_model.hpp"

namespace moura {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

struct Table8Row {
  double alpha_deg, acc_x, acc_y, acc_z, acc_g;
};
constexpr Table8Row kTable8[] = {
    {4.9719, 0.2299, 0.7839, -0.4297, 0.92302}, {11.5369, 0.3043, 0.7182, -0.4747, 0.9131},
    {19.4711, 0.3953, 0.6261, -0.5170, 0.9031}, {30.0000, 0.5080, 0.4920, -0.5483, 0.8948},
    {41.8103, 0.6411, 0.3583, -0.6114, 0.9556},
};

TEST(Tilt, Table8RowsGiveTheirAlphaWithinOneAndAHalfDegreesByTheLinearFit) {
  const TiltConfig t = test::paper_tilt();
  for (const Table8Row& r : kTable8) {
    const Tilt tilt = tilt_from_accelerometer(t, {r.acc_x, r.acc_y, r.acc_z});
    ASSERT_TRUE(tilt.valid);
    EXPECT_NEAR(tilt.alpha / kDeg, r.alpha_deg, 1.5) << "Table 8 row α = " << r.alpha_deg;
  }
}

TEST(Tilt, Table8RowsWithinThirtyDegreesGiveTheirAlphaByThePolynomialFit) {
  TiltConfig t = test::paper_tilt();
  t.fit = TiltConfig::Fit::polynomial;
  for (const Table8Row& r : kTable8) {
    const Tilt tilt = tilt_from_accelerometer(t, {r.acc_x, r.acc_y, r.acc_z});
    // Eq. 16 is 2.5° off at 41.8° (Table 8's last row), beyond the 1 % the paper claims up to ±40°.
    if (r.alpha_deg <= 30) {
      EXPECT_NEAR(tilt.alpha / kDeg, r.alpha_deg, 1.5) << "Table 8 row α = " << r.alpha_deg;
    }
  }
}

TEST(Tilt, Table8ModulusIsTheRowsAccColumn) {
  TiltConfig t = test::paper_tilt();
  t.gravity_correction = {1, 0, 0, 0, 0};
  for (const Table8Row& r : kTable8)
    EXPECT_NEAR(tilt_from_accelerometer(t, {r.acc_x, r.acc_y, r.acc_z}).g, r.acc_g,
                2e-4);  // B_exp ≈ orthonormal
}

// The quadratic gravity correction shipped in config/moura-qm.toml is the least-squares fit of
// Table 8's modulus against α (the paper gives no coefficients).
TEST(Tilt, GravityCorrectionIsTheLeastSquaresFitOfTable8) {
  Eigen::MatrixXd a(5, 3);
  Eigen::VectorXd g(5);
  for (int i = 0; i < 5; ++i) {
    const double al = kTable8[i].alpha_deg;
    a.row(i) << 1, al, al * al;
    g(i) = kTable8[i].acc_g;
  }
  const Eigen::Vector3d k = a.colPivHouseholderQr().solve(g);
  const auto shipped = test::paper_tilt().gravity_correction;
  EXPECT_NEAR(k(0), shipped[0], 1e-5);
  EXPECT_NEAR(k(1), shipped[1], 1e-7);
  EXPECT_NEAR(k(2), shipped[2], 1e-8);
  // Corrected, the five rows are 1 g within 1.5 % (the paper's 0.01 % cannot come from these five rows).
  const TiltConfig t = test::paper_tilt();
  for (const Table8Row& r : kTable8)
    EXPECT_NEAR(tilt_from_accelerometer(t, {r.acc_x, r.acc_y, r.acc_z}).g, 1.0, 0.015);
}

TEST(Tilt, AccelerometerForTiltInvertsBothFits) {
  for (auto fit : {TiltConfig::Fit::linear, TiltConfig::Fit::polynomial}) {
    TiltConfig t = test::paper_tilt();
    t.fit = fit;
    for (double a : {-25.0, -3.0, 0.0, 7.5, 28.0})
      for (double b : {-20.0, 0.0, 12.0}) {
        const Vector3 acc = accelerometer_for_tilt(t, a * kDeg, b * kDeg, 1.0);
        const Tilt back = tilt_from_accelerometer(t, acc);
        EXPECT_NEAR(back.alpha / kDeg, a, 1e-9);
        EXPECT_NEAR(back.beta / kDeg, b, 1e-9);
        EXPECT_NEAR(back.g, 1.0, 1e-12);
      }
  }
}

TEST(Tilt, ZeroAccelerometerGivesNoTilt) {
  EXPECT_FALSE(tilt_from_accelerometer(test::paper_tilt(), {0, 0, 0}).valid);
}

TEST(Orientation, TiltOfTheBoxToStationMatrixIsItsAlpha) {
  OrientationConfig o;
  o.azimuth_deg = 33;
  const Eigen::Matrix3d m = box_to_station(o, 12 * kDeg, 0);
  double a, b;
  tilt_of(m, a, b);
  EXPECT_NEAR(a / kDeg, 12, 1e-12);
  EXPECT_NEAR(b / kDeg, 0, 1e-12);
  EXPECT_NEAR((m * m.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
}

}  // namespace
}  // namespace moura
