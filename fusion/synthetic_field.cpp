#include "fusion/synthetic_field.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>

namespace moura {

SyntheticField::SyntheticField(SyntheticFieldOptions options) : o_(std::move(options)), rng_(o_.seed) {}

double SyntheticField::storm_delta_h(TimeNs t) const {
  double dh = 0;
  for (const SyntheticStorm& s : o_.storms) {
    if (t < s.onset) continue;
    const double h = static_cast<double>(t - s.onset) / (3600.0 * kNsPerSecond);
    // The commencement decays within ~2 h; the ring current grows smoothly to the minimum and
    // decays exponentially.
    dh += s.sc_amplitude_nt * std::exp(-h / 2.0);
    if (h < s.main_phase_h) {
      const double f = std::sin(0.5 * std::numbers::pi * h / s.main_phase_h);
      dh += s.delta_h_min_nt * f * f;
    } else {
      dh += s.delta_h_min_nt * std::exp(-(h - s.main_phase_h) / s.recovery_h);
    }
  }
  return dh;
}

std::vector<FieldSample> SyntheticField::generate(TimeNs start, TimeNs step, std::size_t n) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<FieldSample> out;
  out.reserve(n);
  const double step_h = static_cast<double>(step) / (3600.0 * kNsPerSecond);
  const double walk = o_.walk_nt_per_sqrt_h * std::sqrt(step_h);
  const double h0 = std::hypot(o_.x0, o_.y0);
  // An Ornstein-Uhlenbeck walk with a 12 h memory: the same statistics at any sample rate.
  const double damping = std::exp(-step_h / 12.0);
  for (std::size_t k = 0; k < n; ++k) {
    const TimeNs t = start + static_cast<TimeNs>(k) * step;
    const std::int64_t day = floor_div(t, kNsPerDay);
    if (day != day_) {
      day_ = day;
      day_scale_ = 1 + o_.sq_day_to_day * normal(rng_);
    }
    // Local time ≈ UTC here; Sq peaks around noon: a dayside bump, flat at night.
    const double hour = static_cast<double>(t - day * kNsPerDay) / (3600.0 * kNsPerSecond);
    const double phase = 2 * std::numbers::pi * (hour - 12.0) / 24.0;
    const double bump = std::max(0.0, std::cos(phase));
    const double sq = day_scale_ * (bump * bump - 0.25);
    walk_x_ = damping * walk_x_ + walk * normal(rng_);
    walk_y_ = damping * walk_y_ + walk * normal(rng_);
    walk_z_ = damping * walk_z_ + walk * normal(rng_);
    const double dh = storm_delta_h(t);
    FieldSample s;
    s.time = t;
    // The storm ΔH along H's direction; a little in Z too.
    s.x = o_.x0 + o_.sq_x_nt * sq + walk_x_ + dh * o_.x0 / h0 + o_.noise_nt * normal(rng_);
    s.y = o_.y0 + o_.sq_y_nt * std::sin(phase) * day_scale_ + walk_y_ + dh * o_.y0 / h0 +
          o_.noise_nt * normal(rng_);
    s.z = o_.z0 - o_.sq_z_nt * sq + walk_z_ + 0.2 * dh + o_.noise_nt * normal(rng_);
    out.push_back(s);
  }
  return out;
}

}  // namespace moura
