#include "fusion/clock_offset.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>

namespace moura {

ClockOffsetEstimator::ClockOffsetEstimator(ClockOffsetOptions options)
    : o_(options),
      width_(static_cast<std::size_t>(2 * options.max_lag + 1)),
      da_(width_, std::numeric_limits<double>::quiet_NaN()),
      db_(width_, std::numeric_limits<double>::quiet_NaN()),
      tag_(width_, std::numeric_limits<std::int64_t>::min()),
      sab_(width_, 0.0),
      saa_(width_, 0.0),
      sbb_(width_, 0.0),
      n_(width_, 0.0) {
  assert(o_.max_lag >= 1 && o_.step > 0);
  if (o_.forgetting_samples > 0) decay_ = std::exp(-1.0 / o_.forgetting_samples);
}

void ClockOffsetEstimator::push(TimeNs t, double a, double b) {
  if (!have_origin_) {
    origin_ = t;
    have_origin_ = true;
  }
  // Nearest grid index.
  const std::int64_t k = floor_div(t - origin_ + o_.step / 2, o_.step);
  const bool valid = std::isfinite(a) && std::isfinite(b);
  if (last_valid_ && k <= last_k_) return;  // not in time order
  if (valid && last_valid_ && k == last_k_ + 1) add_difference(k, a - last_a_, b - last_b_);
  last_k_ = k;
  last_a_ = a;
  last_b_ = b;
  last_valid_ = valid;
}

void ClockOffsetEstimator::add_difference(std::int64_t k, double da, double db) {
  const auto slot = [&](std::int64_t i) {
    return static_cast<std::size_t>(
        ((i % static_cast<std::int64_t>(width_)) + static_cast<std::int64_t>(width_)) %
        static_cast<std::int64_t>(width_));
  };
  if (decay_ < 1)
    for (std::size_t i = 0; i < width_; ++i) {
      sab_[i] *= decay_, saa_[i] *= decay_, sbb_[i] *= decay_, n_[i] *= decay_;
    }
  da_[slot(k)] = da;
  db_[slot(k)] = db;
  tag_[slot(k)] = k;
  const auto L = static_cast<std::int64_t>(o_.max_lag);
  // Lag ℓ pairs MOURA at j with the reference at j + ℓ. New reference value at k: ℓ ≥ 0 with MOURA
  // at k − ℓ; new MOURA value at k: ℓ < 0 with the reference at k + ℓ.
  for (std::int64_t l = 0; l <= L; ++l) {
    const std::size_t s = slot(k - l);
    if (tag_[s] != k - l) continue;
    const auto i = static_cast<std::size_t>(l + L);
    sab_[i] += da_[s] * db;
    saa_[i] += da_[s] * da_[s];
    sbb_[i] += db * db;
    n_[i] += 1;
  }
  for (std::int64_t l = -L; l < 0; ++l) {
    const std::size_t s = slot(k + l);
    if (tag_[s] != k + l) continue;
    const auto i = static_cast<std::size_t>(l + L);
    sab_[i] += da * db_[s];
    saa_[i] += da * da;
    sbb_[i] += db_[s] * db_[s];
    n_[i] += 1;
  }
}

ClockOffsetResult ClockOffsetEstimator::result() const {
  ClockOffsetResult r;
  r.correlation.assign(width_, 0.0);
  r.n = static_cast<std::size_t>(n_[static_cast<std::size_t>(o_.max_lag)]);
  std::size_t best = 0;
  for (std::size_t i = 0; i < width_; ++i) {
    const double d = std::sqrt(saa_[i] * sbb_[i]);
    r.correlation[i] = d > 0 ? sab_[i] / d : 0.0;
    if (r.correlation[i] > r.correlation[best]) best = i;
  }
  if (r.n < 10) {
    r.reason = "fewer than 10 pairs of differences";
    return r;
  }
  r.peak_lag = static_cast<int>(best) - o_.max_lag;
  r.peak_correlation = r.correlation[best];
  if (r.peak_correlation < o_.min_peak_correlation) {
    r.reason = "no correlation peak (the day may be too quiet, or the streams unrelated)";
    return r;
  }
  if (best == 0 || best + 1 == width_) {
    r.reason = "the peak is at the edge of the lag range";
    return r;
  }
  if (o_.interpolation == PeakInterpolation::phase) {
    // S(f) = Σ_m C(ℓ* + m) e^{−i2πfm} over lags symmetric about the peak; a peak at ℓ* + s of a
    // symmetric shape has arg S(f) = −2πfs. Weighted least squares through the origin, weights |S|,
    // at ten frequencies from phase_min_frequency to phase_max_frequency.
    const int m_max = std::min(static_cast<int>(best), static_cast<int>(width_ - 1 - best));
    double num = 0, den = 0;
    for (int j = 0; j < 10; ++j) {
      const double f = o_.phase_min_frequency + (o_.phase_max_frequency - o_.phase_min_frequency) * j / 9;
      double re = 0, im = 0;
      for (int m = -m_max; m <= m_max; ++m) {
        const double c = r.correlation[static_cast<std::size_t>(static_cast<int>(best) + m)];
        re += c * std::cos(2 * std::numbers::pi * f * m);
        im -= c * std::sin(2 * std::numbers::pi * f * m);
      }
      // A truncated correlation's spectrum can be negative at some frequencies (the rectangular
      // window's side lobes): the phase is taken modulo π, safe because |2πfs| ≤ 0.2π here. (A
      // Bartlett taper would keep it positive but pulls s toward the integer lag: tried, 2× worse.)
      if (re < 0) re = -re, im = -im;
      const double w = std::hypot(re, im), phi = std::atan2(im, re);
      num += w * phi * f;
      den += w * f * f;
    }
    r.sub_sample = den > 0 ? std::clamp(-num / (2 * std::numbers::pi * den), -1.0, 1.0) : 0.0;
  } else {
    double ym = r.correlation[best - 1], y0 = r.correlation[best], yp = r.correlation[best + 1];
    if (o_.interpolation == PeakInterpolation::gaussian && ym > 0 && yp > 0) {
      ym = std::log(ym), y0 = std::log(y0), yp = std::log(yp);
    }
    const double denom = ym - 2 * y0 + yp;
    r.sub_sample = denom < 0 ? 0.5 * (ym - yp) / denom : 0.0;
  }
  r.valid = true;
  // MOURA at j matches the reference at j + ℓ: MOURA's stamps are late by −ℓ samples.
  r.offset_s = -(r.peak_lag + r.sub_sample) * static_cast<double>(o_.step) / kNsPerSecond;
  return r;
}

}  // namespace moura
