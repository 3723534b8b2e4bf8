// Raw frame → calibrated sample (docs/architecture.md §1, §4): Eq. 1 flip and VREG normalisation, Eq. 18 gain
// and offset at TMP1/TMP2, offset-coil removal with C_i(T) (Table 11 fit), B_box = U_s⁻¹ · p_s per
// sensor (Table 7 or an explicit matrix), tilt (Eqs. 9, 14–17 or fixed), then the station frame and the
// gradient. Pure arithmetic; the per-config work (matrix inverses) is done once, in the constructor.
#pragma once

#include <cstdint>

#include <Eigen/Dense>

#include "fusion/calibrated_sample.hpp"
#include "fusion/instrument_config.hpp"
#include "fusion/raw_frame.hpp"

namespace moura {

class Calibrator {
 public:
  explicit Calibrator(const InstrumentConfig& config);

  // `unusable` is a bit set over the axes (bit i = axis i, X1..Z2): an axis the frame check
  // suppressed or found saturated. Such a sensor's vector is NaN. `flags` is copied into the sample.
  CalibratedSample calibrate(const RawFrame& frame, std::uint32_t unusable, std::uint32_t flags) const;

  // The projections p_i = u_i · B_box (nT) of one frame, before geometry: for tests and estimators.
  std::array<double, kAxisCount> projections(const RawFrame& frame) const;

  const InstrumentConfig& config() const { return config_; }

 private:
  // All made from the configuration: no dynamic state, nothing for checkpoints.
  InstrumentConfig config_;
  std::array<Eigen::Matrix3d, 2> axes_inverse_;  // U_s⁻¹
  Eigen::Matrix3d fixed_box_to_station_;         // used when the tilt is fixed or M explicit
  bool fixed_orientation_ = false;
  Eigen::Matrix3d acc_to_box_;  // B_exp (Eq. 9)
  double cos_azimuth_ = 1, sin_azimuth_ = 0;
};

}  // namespace moura
