#include "fusion/offset_drift.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <utility>

namespace moura {

namespace {
constexpr TimeNs kMaxDifferenceGap = 5 * kNsPerMinute;  // consecutive samples for ρ
}

void OffsetDriftEstimator::Sums::add(const Sums& o) {
  w += o.w, wx += o.wx, wy += o.wy, wxx += o.wxx, wxy += o.wxy, wyy += o.wyy;
  n += o.n, x += o.x, y += o.y, xx += o.xx, xy += o.xy, yy += o.yy;
  dn += o.dn, dxx += o.dxx, dxy += o.dxy, dyy += o.dyy;
  t += o.t, out += o.out;
  t_min = std::min(t_min, o.t_min);
  t_max = std::max(t_max, o.t_max);
}

OffsetDriftEstimator::OffsetDriftEstimator(AxisOffsetModel model, OffsetDriftOptions options)
    : m_(std::move(model)), o_(options) {}

double OffsetDriftEstimator::gain_at(double temp) const {
  return m_.gain * (1 - m_.gain_drift_per_c * (temp - m_.gain_reference_c));
}

double OffsetDriftEstimator::regressor(double temp) const {
  return m_.offset_nt * (temp - m_.offset_reference_c) / gain_at(temp);
}

void OffsetDriftEstimator::push(TimeNs t, double temp, double r) {
  if (!std::isfinite(temp) || !std::isfinite(r)) return;
  const std::int64_t key = floor_div(t, o_.block);
  if (!have_current_) {
    current_ = Block{key, {}};
    have_current_ = true;
  } else if (key != current_.key) {
    close_block();
    current_ = Block{key, {}};
  }
  const double x_abs = regressor(temp);
  if (!have_x0_) {
    x0_ = x_abs;
    have_x0_ = true;
  }
  const double x = x_abs - x0_;
  // Huber weight against the previous block's fit, once there is a fit worth trusting.
  double w = 1;
  if (fit_.valid && fit_.scale > 0) {
    const double e = std::abs(r - fit_.a - fit_.b * x);
    const double k = o_.huber_k * fit_.scale;
    if (e > k) w = k / e;
  }
  Sums& s = current_.s;
  s.w += w, s.wx += w * x, s.wy += w * r, s.wxx += w * x * x, s.wxy += w * x * r, s.wyy += w * r * r;
  s.n += 1, s.x += x, s.y += r, s.xx += x * x, s.xy += x * r, s.yy += r * r;
  if (have_prev_ && t > prev_t_ && t - prev_t_ <= kMaxDifferenceGap) {
    const double dx = x - prev_x_, dy = r - prev_y_;
    s.dn += w, s.dxx += w * dx * dx, s.dxy += w * dx * dy, s.dyy += w * dy * dy;
  }
  s.t += temp;
  s.out += r * gain_at(temp);
  s.t_min = std::min(s.t_min, temp);
  s.t_max = std::max(s.t_max, temp);
  have_prev_ = true;
  prev_t_ = t;
  prev_x_ = x;
  prev_y_ = r;
  last_t_ = t;
}

void OffsetDriftEstimator::close_block() {
  ring_.push_back(current_);
  // The sliding window: blocks older than window_blocks before the newest go (gaps count as blocks).
  while (!ring_.empty() && ring_.front().key <= current_.key - static_cast<std::int64_t>(o_.window_blocks))
    ring_.erase(ring_.begin());
  const RegressionEstimate e = regress(totals(o_.window_blocks));
  fit_.valid = e.valid;
  if (e.valid) {
    fit_.b = e.per_c - m_.applied_offset_drift_per_c;
    fit_.a = e.bias_nt + fit_.b * x0_;
    // The weighted residual scatter, from the sums.
    const Sums s = totals(o_.window_blocks);
    const double sse = s.wyy - 2 * fit_.a * s.wy - 2 * fit_.b * s.wxy + fit_.a * fit_.a * s.w +
                       2 * fit_.a * fit_.b * s.wx + fit_.b * fit_.b * s.wxx;
    fit_.scale = s.w > 2 ? std::sqrt(std::max(sse, 0.0) / (s.w - 2)) : 0;
  }
}

OffsetDriftEstimator::Sums OffsetDriftEstimator::totals(std::size_t last_blocks) const {
  Sums s;
  if (!have_current_) return s;
  const std::int64_t newest = current_.key;
  for (const Block& b : ring_)
    if (b.key > newest - static_cast<std::int64_t>(last_blocks)) s.add(b.s);
  if (ring_.empty() || ring_.back().key != current_.key) s.add(current_.s);
  return s;
}

RegressionEstimate OffsetDriftEstimator::regress(const Sums& s) const {
  RegressionEstimate e;
  e.n = static_cast<std::size_t>(s.n);
  if (s.n > 0) {
    e.temperature_min_c = s.t_min;
    e.temperature_max_c = s.t_max;
    e.temperature_span_c = s.t_max - s.t_min;
    e.residual_rms_before_nt = std::sqrt(s.yy / s.n);
  }
  if (e.n < o_.min_samples) {
    e.reason = fmt::format("{} samples, {} needed", e.n, o_.min_samples);
    return e;
  }
  if (e.temperature_span_c < o_.min_span_c) {
    e.reason = fmt::format(
        "temperature span {:.2f} °C is below the {:.2f} °C needed to separate the bias from "
        "the coefficient",
        e.temperature_span_c, o_.min_span_c);
    return e;
  }
  const double det = s.w * s.wxx - s.wx * s.wx;
  if (!(det > 0)) {
    e.reason = "singular regression";
    return e;
  }
  const double b = (s.w * s.wxy - s.wx * s.wy) / det;
  const double a = (s.wy - b * s.wx) / s.w;
  const double sse =
      std::max(0.0, s.wyy - 2 * a * s.wy - 2 * b * s.wxy + a * a * s.w + 2 * a * b * s.wx + b * b * s.wxx);
  const double sigma2 = sse / std::max(s.w - 2, 1.0);
  // ρ from the consecutive differences: E[(e_k − e_{k−1})²] = 2σ²(1 − ρ).
  double rho = 0;
  if (s.dn > 10 && sse > 0) {
    const double dsse = std::max(0.0, s.dyy - 2 * b * s.dxy + b * b * s.dxx);
    rho = std::clamp(1 - (dsse / s.dn) / (2 * sse / s.w), 0.0, 0.99);
  }
  const double inflation = (1 + rho) / (1 - rho);
  e.autocorrelation = rho;
  const double var_b = sigma2 * s.w / det * inflation;
  const double var_a = sigma2 * s.wxx / det * inflation;
  const double cov_ab = -sigma2 * s.wx / det * inflation;
  e.valid = true;
  e.per_c = m_.applied_offset_drift_per_c + b;
  e.ppm_per_c = e.per_c * 1e6;
  e.stderr_per_c = std::sqrt(var_b);
  e.stderr_ppm_per_c = e.stderr_per_c * 1e6;
  // The bias at x = 0 (T = T_OFFSET), un-centring: y = a + b (x − x0).
  e.bias_nt = a - b * x0_;
  e.stderr_bias_nt = std::sqrt(std::max(0.0, var_a + x0_ * x0_ * var_b - 2 * x0_ * cov_ab));
  // r − δ·x over the window, x = x_c + x0.
  const double sxy = s.xy + x0_ * s.y;
  const double sxx = s.xx + 2 * x0_ * s.x + s.n * x0_ * x0_;
  e.residual_rms_after_nt = std::sqrt(std::max(0.0, (s.yy - 2 * b * sxy + b * b * sxx) / s.n));
  return e;
}

OffsetDriftEstimate OffsetDriftEstimator::result() const {
  OffsetDriftEstimate out;
  out.axis = m_.axis;
  out.time = last_t_;
  out.regression = regress(totals(o_.window_blocks));
  const Sums s = totals(o_.eq22_blocks);
  Eq22Estimate& q = out.eq22;
  q.n = static_cast<std::size_t>(s.n);
  if (s.n == 0) {
    q.reason = "no samples";
    return out;
  }
  q.temperature_c = s.t / s.n;
  q.mean_difference_nt = s.out / s.n;
  const double distance = m_.offset_reference_c - q.temperature_c;
  if (std::abs(distance) < o_.eq22_min_distance_c) {
    q.reason = fmt::format("T_SPT {:.2f} °C is within {:.2f} °C of T_OFFSET {:.2f} °C", q.temperature_c,
                           o_.eq22_min_distance_c, m_.offset_reference_c);
    return out;
  }
  if (m_.offset_nt == 0) {
    q.reason = "OFFSET is zero";
    return out;
  }
  // Eq. 22 (erratum 5), the minus sign being the one that gives back a simulated ΔOFFSET.
  const double correction = ((m_.offset_nt - q.mean_difference_nt) / m_.offset_nt - 1) / distance;
  q.valid = true;
  q.per_c = m_.applied_offset_drift_per_c + correction;
  q.ppm_per_c = q.per_c * 1e6;
  return out;
}

}  // namespace moura
