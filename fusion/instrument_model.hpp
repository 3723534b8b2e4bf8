// The MOURA instrument model of docs/architecture.md §4 (paper Eqs. 1, 4, 9, 14–18; Tables 5, 7, 11), in both
// directions: the calibrator inverts it, the simulator runs it forwards. Angles in radians inside.
//
//   m_i = S · (SET_i − RESET_i) / (2 · VREG)                                      (Eq. 1, with S)
//   m_i = GAIN_i·(1 − ΔGAIN_i·(T − T_G,s))·(u_i · B_box) + C_i(T)·coil_i
//         − OFFSET_i·(1 − ΔOFFSET_i·(T − T_OFFSET,s))                            (Eq. 18, erratum 1)
//   C_i(T) = C_i + dC_i/dT · (T − T_ref,s)                                        (Table 11 fit)
//   B_station = M · B_box,  M = R_z(azimuth) · R_y(β) · R_x(α)  or an explicit matrix.
#pragma once

#include <Eigen/Dense>

#include "fusion/instrument_config.hpp"

namespace moura {

inline Eigen::Matrix3d to_eigen(const Matrix3& m) {
  Eigen::Matrix3d e;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      e(r, c) = m[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
  return e;
}
inline Matrix3 from_eigen(const Eigen::Matrix3d& e) {
  Matrix3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      m[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] = e(r, c);
  return m;
}

// The temperature-dependent terms of one axis at temperature T (Eq. 18).
struct AxisTerms {
  double gain;           // GAIN_i · (1 − ΔGAIN_i · (T − T_G,s))
  double coil_constant;  // C_i(T)
  double offset_nt;      // OFFSET_i · (1 − ΔOFFSET_i · (T − T_OFFSET,s))
};
// Inline: the frame check and the calibrator take it for six axes of every frame.
inline AxisTerms axis_terms(const SensorConfig& s, int component, double t) {
  const AxisCalibration& a = s.axis[static_cast<std::size_t>(component)];
  return {a.gain * (1 - a.gain_drift_per_c * (t - s.gain_reference_temperature_c)),
          a.coil_constant + a.coil_constant_per_c * (t - s.coil_reference_temperature_c),
          a.offset_nt * (1 - a.offset_drift_per_c * (t - s.offset_reference_temperature_c))};
}

// Unit directions of a sensor's axes in the box frame, one row each (u_x, u_y, u_z).
//  table7: each axis is tilted by the δ of the two planes it belongs to (Eq. 4, "direct composition"
//  of Sect. 3.1.2): u_x ∝ (1, −tan δ_xy, −tan δ_xz), u_y ∝ (tan δ_xy, 1, −tan δ_yz),
//  u_z ∝ (tan δ_xz, tan δ_yz, 1), so that each projection on a plane is turned by exactly δ; then the
//  signs of P say which axes are reversed (P_ij = s_i · s_j; s_z = +1 fixes the overall sign).
Eigen::Matrix3d sensor_axes(const AxisGeometry& geometry);
// The axis signs implied by Table 7's P (erratum 6: X1, Y1 come out opposite to X2, Y2).
Eigen::Vector3d axis_signs(const AxisGeometry& geometry);

struct Tilt {
  double alpha = 0;  // rad, around +X of the box (Table 8)
  double beta = 0;   // rad, around +Y of the box
  double g = 0;      // gravity modulus, g (NaN when unknown)
  bool valid = true;
};
// α, β from the accelerometer (Eq. 9 change of basis, then Eqs. 14–15 or 16–17), and the gravity
// modulus with its quadratic correction.
Tilt tilt_from_accelerometer(const TiltConfig& tilt, const Vector3& acc);
// The same with B_exp already as a matrix (the calibrator's per-frame path).
Tilt tilt_from_accelerometer(const TiltConfig& tilt, const Eigen::Matrix3d& acc_to_box, const Vector3& acc);
// The fixed tilt of the config (g from the accelerometer's modulus, uncorrected).
Tilt configured_tilt(const TiltConfig& tilt, const Vector3& acc);
// The accelerometer reading that `tilt_from_accelerometer` turns into (alpha, beta, g): the fit is
// inverted (for the polynomial, the root nearest the linear fit's), then B_exp⁻¹.
Vector3 accelerometer_for_tilt(const TiltConfig& tilt, double alpha, double beta, double g);

// R_z(azimuth) · R_y(β) · R_x(α), or the explicit matrix.
Eigen::Matrix3d box_to_station(const OrientationConfig& orientation, double alpha, double beta);
// R_z · R_y(β) · R_x(α) with R_z given by its cosine and sine.
Eigen::Matrix3d rotation_zyx(double cos_z, double sin_z, double beta, double alpha);
// The exact tilt of a box whose box-to-station matrix is M (gravity seen by the box, Eqs. 14–15 form).
void tilt_of(const Eigen::Matrix3d& box_to_station, double& alpha, double& beta);

}  // namespace moura
