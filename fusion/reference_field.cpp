#include "fusion/reference_field.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace moura {

ReferenceSeries::ReferenceSeries(std::vector<ReferenceSample> samples) {
  samples_.reserve(samples.size());
  for (const ReferenceSample& s : samples)
    if (samples_.empty() || s.time > samples_.back().time) samples_.push_back(s);
}

std::optional<Vector3> ReferenceSeries::at(TimeNs t) const {
  if (samples_.empty() || t < samples_.front().time || t > samples_.back().time) return std::nullopt;
  if (hint_ >= samples_.size() || samples_[hint_].time > t) hint_ = 0;
  if (hint_ + 1 < samples_.size() && samples_[hint_ + 1].time <= t) {
    // Step forward a little, then search if the frames jumped far ahead.
    std::size_t i = hint_;
    for (int k = 0; k < 4 && i + 1 < samples_.size() && samples_[i + 1].time <= t; ++k)
      ++i;
    if (i + 1 < samples_.size() && samples_[i + 1].time <= t) {
      auto it = std::upper_bound(samples_.begin() + static_cast<std::ptrdiff_t>(i), samples_.end(), t,
                                 [](TimeNs v, const ReferenceSample& s) { return v < s.time; });
      i = static_cast<std::size_t>(it - samples_.begin()) - 1;
    }
    hint_ = i;
  }
  const ReferenceSample& a = samples_[hint_];
  if (a.time == t || hint_ + 1 == samples_.size()) {
    for (double v : a.b)
      if (!std::isfinite(v)) return std::nullopt;
    return a.b;
  }
  const ReferenceSample& b = samples_[hint_ + 1];
  const double w = static_cast<double>(t - a.time) / static_cast<double>(b.time - a.time);
  Vector3 out;
  for (std::size_t k = 0; k < 3; ++k) {
    if (!std::isfinite(a.b[k]) || !std::isfinite(b.b[k])) return std::nullopt;
    out[k] = a.b[k] + w * (b.b[k] - a.b[k]);
  }
  return out;
}

Vector3 synthetic_field(const SyntheticFieldConfig& c, TimeNs t) {
  constexpr double kTwoPi = 2 * std::numbers::pi;
  const double hour = static_cast<double>(t - floor_div(t, kNsPerDay) * kNsPerDay) / (3600.0 * kNsPerSecond);
  const double phase = kTwoPi * (hour - c.sq_peak_hour_utc) / 24;
  Vector3 b = c.main_field_nt;
  // Sq: X peaks near local noon, Y swings through it, Z moves against X (a mid-latitude quiet day).
  b[0] += c.sq_amplitude_nt * std::cos(phase);
  b[1] += 0.5 * c.sq_amplitude_nt * std::sin(phase);
  b[2] -= 0.3 * c.sq_amplitude_nt * std::cos(phase);
  if (c.storm && t >= c.storm_onset) {
    const double tau_h = static_cast<double>(t - c.storm_onset) / (3600.0 * kNsPerSecond);
    double dh = c.storm_commencement_nt * std::exp(-tau_h / 2);
    dh += tau_h < c.storm_main_phase_h
              ? c.storm_main_phase_nt * tau_h / c.storm_main_phase_h
              : c.storm_main_phase_nt * std::exp(-(tau_h - c.storm_main_phase_h) / c.storm_recovery_h);
    const double h = std::hypot(b[0], b[1]);
    if (h > 0) {
      b[0] += dh * b[0] / h;
      b[1] += dh * b[1] / h;
    }
  }
  return b;
}

}  // namespace moura
