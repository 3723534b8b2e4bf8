#include "fusion/rotation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

namespace moura {

namespace {
constexpr double kDeg = 180.0 / std::numbers::pi;

// argmax over rotations of tr(R·H), H = Σ w p qᵀ (Kabsch, with the reflection removed).
Eigen::Matrix3d kabsch(const Eigen::Matrix3d& h) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d u = svd.matrixU(), v = svd.matrixV();
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (v * u.transpose()).determinant() < 0 ? -1.0 : 1.0;
  return v * d * u.transpose();
}
}  // namespace

Eigen::Vector3d euler_zyx(const Eigen::Matrix3d& r) {
  return {std::atan2(r(2, 1), r(2, 2)), -std::asin(std::clamp(r(2, 0), -1.0, 1.0)),
          std::atan2(r(1, 0), r(0, 0))};
}

Eigen::Matrix3d rotation_zyx(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

RotationEstimator::RotationEstimator(RotationOptions options) : o_(options) {}

void RotationEstimator::push_field(const Eigen::Vector3d& box, const Eigen::Vector3d& station) {
  if (!box.allFinite() || !station.allFinite()) return;
  if (!have_ref_) {
    ref_p_ = box;
    ref_q_ = station;
    have_ref_ = true;
  }
  const Eigen::Vector3d p = box - ref_p_, q = station - ref_q_;
  n_ += 1;
  sp_ += p;
  sq_ += q;
  spq_ += p * q.transpose();
  spp_ += p * p.transpose();
  sqq_ += q * q.transpose();
}

void RotationEstimator::push_gravity(const Eigen::Vector3d& down_box) {
  const double norm = down_box.norm();
  if (!(norm > 0) || !down_box.allFinite()) return;
  sg_ += down_box / norm;
  ng_ += 1;
}

RotationResult RotationEstimator::result() const {
  RotationResult r;
  r.n = static_cast<std::size_t>(n_);
  if (r.n < o_.min_samples) {
    r.reason = fmt::format("{} field samples, {} needed", r.n, o_.min_samples);
    return r;
  }
  // De-meaned second moments.
  const Eigen::Vector3d mp = sp_ / n_, mq = sq_ / n_;
  const Eigen::Matrix3d h = spq_ - n_ * mp * mq.transpose();
  const Eigen::Matrix3d pp = spp_ - n_ * mp * mp.transpose();
  const Eigen::Matrix3d qq = sqq_ - n_ * mq * mq.transpose();
  const bool gravity = ng_ > 0;
  const Eigen::Vector3d g_box = gravity ? Eigen::Vector3d(sg_.normalized()) : Eigen::Vector3d::Zero();
  const Eigen::Vector3d down = Eigen::Vector3d::UnitZ();
  const double sg = o_.gravity_sigma_deg / kDeg;

  const auto rss_of = [&](const Eigen::Matrix3d& rot) {
    return std::max(0.0, qq.trace() + pp.trace() - 2 * (rot * h).trace());
  };
  // Pass 1 sets σ_B (from the field alone when it can, else a nominal 1 nT); pass 2 weighs with it.
  double sigma_b2 = 1.0;
  Eigen::Matrix3d rot =
      kabsch(h + (gravity ? Eigen::Matrix3d(g_box * down.transpose() / (sg * sg)) : Eigen::Matrix3d::Zero()));
  const double dof = std::max(1.0, 3 * n_ - 3 - 3);
  for (int pass = 0; pass < 2; ++pass) {
    sigma_b2 = std::max(rss_of(rot) / dof, 1e-12);
    Eigen::Matrix3d hw = h / sigma_b2;
    if (gravity) hw += g_box * down.transpose() / (sg * sg);
    rot = kabsch(hw);
  }
  r.box_to_station = rot;
  r.used_gravity = gravity;
  r.field_sigma_nt = std::sqrt(sigma_b2);
  r.residual_rms_nt = std::sqrt(rss_of(rot) / (3 * n_));
  const Eigen::Vector3d e = euler_zyx(rot);
  r.roll_deg = e(0) * kDeg, r.pitch_deg = e(1) * kDeg, r.yaw_deg = e(2) * kDeg;
  // Information about a small rotation ω (station axes).
  const Eigen::Matrix3d rp = rot * pp * rot.transpose();
  Eigen::Matrix3d info = (rp.trace() * Eigen::Matrix3d::Identity() - rp) / sigma_b2;
  if (gravity) {
    const Eigen::Vector3d g = rot * g_box;
    info += (Eigen::Matrix3d::Identity() - g * g.transpose()) / (sg * sg);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(info);
  const double lmin = eig.eigenvalues()(0), lmax = eig.eigenvalues()(2);
  // The weakest axis, signed so that its largest component is positive (for a stable message).
  Eigen::Vector3d weak = eig.eigenvectors().col(0);
  Eigen::Index largest = 0;
  weak.cwiseAbs().maxCoeff(&largest);
  if (weak(largest) < 0) weak = -weak;
  r.valid = true;
  if (!(lmin > lmax * 1e-12)) {
    r.ill_conditioned = true;
    const Eigen::Vector3d axis = weak + Eigen::Vector3d::Zero();  // (+0: no "-0.00")
    r.warning = fmt::format(
        "singular: a rotation about ({:.2f}, {:.2f}, {:.2f}) (north, east, down) is not observable", axis(0),
        axis(1), axis(2));
    r.sigma_deg.setConstant(std::numeric_limits<double>::infinity());
    return r;
  }
  r.covariance_rad2 = info.inverse();
  for (int i = 0; i < 3; ++i)
    r.sigma_deg(i) = std::sqrt(r.covariance_rad2(i, i)) * kDeg;
  const double worst = std::sqrt(1 / lmin) * kDeg;
  if (worst > o_.warn_sigma_deg) {
    r.ill_conditioned = true;
    const Eigen::Vector3d axis = weak + Eigen::Vector3d::Zero();  // (+0: no "-0.00")
    r.warning =
        fmt::format("ill-conditioned: σ = {:.2f}° about ({:.2f}, {:.2f}, {:.2f}) (north, east, down){}",
                    worst, axis(0), axis(1), axis(2), gravity ? "" : "; no gravity direction was given");
  }
  return r;
}

}  // namespace moura
