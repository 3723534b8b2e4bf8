// The rotation R from the MOURA box frame to the station frame (north, east, down), estimated from
// the data (docs/architecture.md §1, aligner): weighted Kabsch/SVD on de-meaned field variations (box,
// station) plus gravity as a second direction — "down" in the box from the accelerometer against (0, 0, 1) —
// because a rotation about B is nearly unobservable from the field alone (variations are mostly
// along a few directions).
//
// Model: q = R·p + noise, p the box variation, q the station one, independent isotropic noise of
// σ_B (estimated from the residuals); gravity with an angular uncertainty σ_g (configured: the
// accelerometer's alignment, not its noise). Uncertainty: the small-angle Hessian of the weighted
// least squares, ω ~ N(0, (A_B/σ_B² + A_g/σ_g²)⁻¹), A = Σ (|Rp|² I − Rp (Rp)ᵀ), ω about the station
// axes. It assumes independent residuals; minute residuals are correlated, so treat σ as a lower
// bound. A warning when an axis' σ exceeds warn_sigma_deg or the information matrix is singular.
//
// Streaming: sufficient statistics only (sums of p, q, p qᵀ, p pᵀ, q qᵀ), O(1) per sample and memory.
#pragma once

#include <cstddef>
#include <string>

#include <Eigen/Dense>

#include "fusion/state_archive.hpp"

namespace moura {

struct RotationOptions {
  double gravity_sigma_deg = 0.5;  // the accelerometer's alignment uncertainty
  double warn_sigma_deg = 0.5;
  std::size_t min_samples = 30;
};

struct RotationResult {
  bool valid = false;
  std::string reason;
  Eigen::Matrix3d box_to_station = Eigen::Matrix3d::Identity();
  // R = Rz(yaw)·Ry(pitch)·Rx(roll), degrees.
  double roll_deg = 0, pitch_deg = 0, yaw_deg = 0;
  Eigen::Vector3d sigma_deg = Eigen::Vector3d::Zero();  // about north, east, down
  Eigen::Matrix3d covariance_rad2 = Eigen::Matrix3d::Zero();
  double residual_rms_nt = 0;  // per component, after the rotation
  double field_sigma_nt = 0;   // σ_B
  bool used_gravity = false;
  bool ill_conditioned = false;
  std::string warning;
  std::size_t n = 0;
};

class RotationEstimator {
 public:
  explicit RotationEstimator(RotationOptions options = {});
  // One field sample in both frames (nT); NaN components: ignored.
  void push_field(const Eigen::Vector3d& box, const Eigen::Vector3d& station);
  // "Down" in the box frame (any magnitude), e.g. −(accelerometer specific force).
  void push_gravity(const Eigen::Vector3d& down_box);
  RotationResult result() const;

 private:
  RotationOptions o_;
  // The state from here on, all of it in serialize() (checkpoints): a new member goes there too.
  double n_ = 0;
  Eigen::Vector3d sp_ = Eigen::Vector3d::Zero(), sq_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spq_ = Eigen::Matrix3d::Zero(), spp_ = Eigen::Matrix3d::Zero(),
                  sqq_ = Eigen::Matrix3d::Zero();
  // Offsets subtracted before summing, to keep the sums of a 50 000 nT field well conditioned.
  bool have_ref_ = false;
  Eigen::Vector3d ref_p_ = Eigen::Vector3d::Zero(), ref_q_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d sg_ = Eigen::Vector3d::Zero();
  double ng_ = 0;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(n_, sp_, sq_, spq_, spp_, sqq_, have_ref_, ref_p_, ref_q_, sg_, ng_);
  }
};

// Euler angles (roll, pitch, yaw, radians) of R = Rz(yaw)·Ry(pitch)·Rx(roll), and back.
Eigen::Vector3d euler_zyx(const Eigen::Matrix3d& r);
Eigen::Matrix3d rotation_zyx(double roll, double pitch, double yaw);

}  // namespace moura
