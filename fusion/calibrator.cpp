#include "fusion/calibrator.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include "fusion/instrument_model.hpp"

namespace moura {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRadToDeg = 180 / std::numbers::pi;
}  // namespace

Calibrator::Calibrator(const InstrumentConfig& config) : config_(config) {
  for (int s = 0; s < 2; ++s)
    axes_inverse_[static_cast<std::size_t>(s)] =
        sensor_axes(config_.sensor[static_cast<std::size_t>(s)].geometry).inverse();
  fixed_orientation_ = config_.orientation.kind == OrientationConfig::Kind::matrix ||
                       config_.tilt.mode == TiltConfig::Mode::fixed;
  const double deg = std::numbers::pi / 180;
  acc_to_box_ = to_eigen(config_.tilt.acc_to_box);
  cos_azimuth_ = std::cos(config_.orientation.azimuth_deg * deg);
  sin_azimuth_ = std::sin(config_.orientation.azimuth_deg * deg);
  fixed_box_to_station_ =
      box_to_station(config_.orientation, config_.tilt.alpha_deg * deg, config_.tilt.beta_deg * deg);
}

std::array<double, kAxisCount> Calibrator::projections(const RawFrame& f) const {
  std::array<double, kAxisCount> p{};
  const double scale = config_.adc_scale_nt_v_per_count / (2 * f.vreg);
  for (int s = 0; s < 2; ++s) {
    const SensorConfig& sensor = config_.sensor[static_cast<std::size_t>(s)];
    const double t = s == 0 ? f.tmp1 : f.tmp2;
    for (int c = 0; c < 3; ++c) {
      const auto i = static_cast<std::size_t>(3 * s + c);
      const double m = scale * (f.set[i] - f.reset[i]);  // Eq. 1
      const AxisTerms k = axis_terms(sensor, c, t);      // Eq. 18 at T = TMP_s
      p[i] = (m - k.coil_constant * f.coil[i] + k.offset_nt) / k.gain;
    }
  }
  return p;
}

CalibratedSample Calibrator::calibrate(const RawFrame& f, std::uint32_t unusable, std::uint32_t flags) const {
  CalibratedSample out;
  out.time = f.time;
  out.seq = f.seq;
  out.tmp1 = f.tmp1;
  out.tmp2 = f.tmp2;
  out.flags = flags;

  Tilt tilt = config_.tilt.mode == TiltConfig::Mode::accelerometer
                  ? tilt_from_accelerometer(config_.tilt, acc_to_box_, f.acc)
                  : configured_tilt(config_.tilt, f.acc);
  if (!tilt.valid) out.flags |= sample_flag::kTiltInvalid;
  out.alpha_deg = tilt.alpha * kRadToDeg;
  out.beta_deg = tilt.beta * kRadToDeg;
  out.g = tilt.g;

  Eigen::Matrix3d m;
  if (fixed_orientation_)
    m = fixed_box_to_station_;
  else if (tilt.valid)
    m = rotation_zyx(cos_azimuth_, sin_azimuth_, tilt.beta, tilt.alpha);
  else
    m.setConstant(kNaN);

  const std::array<double, kAxisCount> p = projections(f);
  for (int s = 0; s < 2; ++s) {
    const auto si = static_cast<std::size_t>(s);
    Vector3& b = out.b[si];
    if ((unusable >> (3 * s)) & 7u) {
      b = {kNaN, kNaN, kNaN};
      continue;
    }
    const Eigen::Vector3d box = axes_inverse_[si] * Eigen::Vector3d(p[3 * si], p[3 * si + 1], p[3 * si + 2]);
    const Eigen::Vector3d st = m * box;
    b = {st.x(), st.y(), st.z()};
  }
  const double inv_baseline = 1 / config_.gradiometer_baseline_m;
  for (std::size_t k = 0; k < 3; ++k)
    out.gradient[k] = (out.b[1][k] - out.b[0][k]) * inv_baseline;  // NaN propagates
  const auto hf = [](const Vector3& b, double& h, double& f) {
    h = std::sqrt(b[0] * b[0] + b[1] * b[1]);
    f = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
  };
  hf(out.b[0], out.h1, out.f1);
  hf(out.b[1], out.h2, out.f2);
  return out;
}

}  // namespace moura
