#include "fusion/instrument_model.hpp"

#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>

namespace moura {

namespace {

constexpr double kDeg = std::numbers::pi / 180;

double sign_of(double v) {
  return v < 0 ? -1.0 : 1.0;
}

// a (degrees) → angle (degrees) through a fit; and back.
double apply_fit(const TiltFit& f, double a_deg) {
  return (f.quadratic * a_deg + f.slope) * a_deg + f.constant_deg;
}
double invert_fit(const TiltFit& f, double angle_deg) {
  const double linear = (angle_deg - f.constant_deg) / f.slope;
  if (f.quadratic == 0) return linear;
  // q·a² + s·a + (c − angle) = 0; the root nearest the linear solution is the one on the fitted branch.
  const double disc = f.slope * f.slope - 4 * f.quadratic * (f.constant_deg - angle_deg);
  if (disc < 0) return linear;
  const double sq = std::sqrt(disc);
  const double r1 = (-f.slope + sq) / (2 * f.quadratic), r2 = (-f.slope - sq) / (2 * f.quadratic);
  return std::abs(r1 - linear) < std::abs(r2 - linear) ? r1 : r2;
}

double gravity_divisor(const TiltConfig& t, double alpha_deg, double beta_deg) {
  const auto& k = t.gravity_correction;
  return k[0] + (k[1] + k[2] * alpha_deg) * alpha_deg + (k[3] + k[4] * beta_deg) * beta_deg;
}

}  // namespace

Eigen::Vector3d axis_signs(const AxisGeometry& g) {
  // P_xy = s_x·s_y, P_xz = s_x·s_z, P_yz = s_y·s_z; with s_z = +1: s_x = sign P_xz, s_y = sign P_yz.
  // A P_xy inconsistent with the other two cannot come from reversed axes; the loader rejects it.
  return {sign_of(g.xz.slope), sign_of(g.yz.slope), 1.0};
}

Eigen::Matrix3d sensor_axes(const AxisGeometry& g) {
  if (g.kind == AxisGeometry::Kind::matrix) return to_eigen(g.axes);
  const double txy = std::tan(g.xy.delta_deg * kDeg), txz = std::tan(g.xz.delta_deg * kDeg),
               tyz = std::tan(g.yz.delta_deg * kDeg);
  Eigen::Matrix3d u;
  u.row(0) = Eigen::RowVector3d(1, -txy, -txz).normalized();
  u.row(1) = Eigen::RowVector3d(txy, 1, -tyz).normalized();
  u.row(2) = Eigen::RowVector3d(txz, tyz, 1).normalized();
  const Eigen::Vector3d s = axis_signs(g);
  for (int k = 0; k < 3; ++k)
    u.row(k) *= s(k);
  return u;
}

Tilt tilt_from_accelerometer(const TiltConfig& t, const Vector3& acc) {
  return tilt_from_accelerometer(t, to_eigen(t.acc_to_box), acc);
}

Tilt tilt_from_accelerometer(const TiltConfig& t, const Eigen::Matrix3d& acc_to_box, const Vector3& acc) {
  const Eigen::Vector3d mou = acc_to_box * Eigen::Vector3d(acc[0], acc[1], acc[2]);
  Tilt out;
  const double norm = mou.norm();
  if (!(norm > 0) || mou.z() == 0) {
    out.valid = false;
    out.alpha = out.beta = out.g = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  // Eqs. 14–17 are written with arctan of the ratio (not atan2): the box never turns over.
  const double ay = std::atan(mou.y() / mou.z()) / kDeg, ax = std::atan(mou.x() / mou.z()) / kDeg;
  const bool poly = t.fit == TiltConfig::Fit::polynomial;
  const double alpha_deg = apply_fit(poly ? t.alpha_polynomial : t.alpha_linear, ay);
  const double beta_deg = apply_fit(poly ? t.beta_polynomial : t.beta_linear, ax);
  out.alpha = alpha_deg * kDeg;
  out.beta = beta_deg * kDeg;
  out.g = norm / gravity_divisor(t, alpha_deg, beta_deg);
  return out;
}

Tilt configured_tilt(const TiltConfig& t, const Vector3& acc) {
  Tilt out;
  out.alpha = t.alpha_deg * kDeg;
  out.beta = t.beta_deg * kDeg;
  out.g = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
  return out;
}

Vector3 accelerometer_for_tilt(const TiltConfig& t, double alpha, double beta, double g) {
  const bool poly = t.fit == TiltConfig::Fit::polynomial;
  const double alpha_deg = alpha / kDeg, beta_deg = beta / kDeg;
  const double ay = invert_fit(poly ? t.alpha_polynomial : t.alpha_linear, alpha_deg) * kDeg;
  const double ax = invert_fit(poly ? t.beta_polynomial : t.beta_linear, beta_deg) * kDeg;
  // MOU_Z < 0 when level (Table 8 through Eq. 9: the box's z axis points down, the accelerometer
  // measures the upward specific force).
  Eigen::Vector3d mou(std::tan(ax), std::tan(ay), 1.0);
  mou *= -1.0 / mou.norm();
  mou *= g * gravity_divisor(t, alpha_deg, beta_deg);
  const Eigen::Vector3d acc = to_eigen(t.acc_to_box).inverse() * mou;
  return {acc.x(), acc.y(), acc.z()};
}

Eigen::Matrix3d box_to_station(const OrientationConfig& o, double alpha, double beta) {
  if (o.kind == OrientationConfig::Kind::matrix) return to_eigen(o.box_to_station);
  const double az = o.azimuth_deg * kDeg;
  return rotation_zyx(std::cos(az), std::sin(az), beta, alpha);
}

Eigen::Matrix3d rotation_zyx(double cos_z, double sin_z, double beta, double alpha) {
  // R_z · R_y(β) · R_x(α) written out: this runs once a frame in the calibrator.
  const double cb = std::cos(beta), sb = std::sin(beta), ca = std::cos(alpha), sa = std::sin(alpha);
  Eigen::Matrix3d ry_rx;
  ry_rx << cb, sb * sa, sb * ca, 0, ca, -sa, -sb, cb * sa, cb * ca;
  Eigen::Matrix3d rz;
  rz << cos_z, -sin_z, 0, sin_z, cos_z, 0, 0, 0, 1;
  return rz * ry_rx;
}

void tilt_of(const Eigen::Matrix3d& m, double& alpha, double& beta) {
  // The upward specific force (0, 0, −1) in the station frame, seen in the box: f = Mᵀ · (0, 0, −1).
  const Eigen::Vector3d f = m.transpose() * Eigen::Vector3d(0, 0, -1);
  alpha = std::atan(f.y() / f.z());
  beta = -std::atan(f.x() / f.z());
}

}  // namespace moura
