#include "fusion/minute_filter.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

namespace moura {

namespace {

// INTERMAGNET Technical Reference Manual, appendix "Filter Coefficients", one-second data: the
// weights at offsets 0 … 45 s; the filter is symmetric (offset −k has the weight of +k). Copied from
// shared/reference/intermagnet-filter-1s-to-1min.csv, which is not installed with moura.
constexpr std::array<double, 46> kIntermagnetHalf{
    0.0251958,  0.02514602, 0.02499727, 0.02475132, 0.02441104, 0.0239804,  0.02346437, 0.02286881,
    0.02220039, 0.02146643, 0.0206748,  0.01983377, 0.01895183, 0.01803763, 0.01709976, 0.01614667,
    0.01518651, 0.01422707, 0.01327563, 0.01233892, 0.01142303, 0.01053338, 0.0096747,  0.0088509,
    0.0080653,  0.0073204,  0.0066181,  0.0059596,  0.0053454,  0.0047755,  0.0042496,  0.0037667,
    0.0033254,  0.0029243,  0.0025614,  0.0022347,  0.0019419,  0.0016809,  0.0014492,  0.0012445,
    0.0010645,  0.000907,   0.00077,    0.000651,   0.000548,   0.000459};

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

FilterCoefficients FilterCoefficients::intermagnet() {
  FilterCoefficients c;
  c.first_offset_s = -45;
  c.weights.resize(91);
  for (int k = -45; k <= 45; ++k)
    c.weights[static_cast<std::size_t>(k + 45)] = kIntermagnetHalf[static_cast<std::size_t>(std::abs(k))];
  c.source = "INTERMAGNET Technical Reference Manual, Filter Coefficients (1 s to 1 min), 91 symmetric taps";
  return c;
}

FilterCoefficients FilterCoefficients::gaussian(int taps, double sigma_s, double centre_offset_s) {
  assert(taps > 0 && sigma_s > 0);
  FilterCoefficients c;
  c.first_offset_s = -(taps - 1) / 2;
  c.weights.resize(static_cast<std::size_t>(taps));
  for (int n = 0; n < taps; ++n) {
    const double d = (c.first_offset_s + n - centre_offset_s) / sigma_s;
    c.weights[static_cast<std::size_t>(n)] = std::exp(-0.5 * d * d);
  }
  c.source = "Gaussian window";
  return c;
}

MinuteFilter::MinuteFilter(std::size_t channels, FilterCoefficients coefficients, double min_weight_fraction)
    : channels_(channels),
      coef_(std::move(coefficients)),
      min_fraction_(min_weight_fraction),
      sum_(channels, 0.0),
      count_(channels, 0),
      ring_second_(kRing, std::numeric_limits<std::int64_t>::min()),
      ring_value_(static_cast<std::size_t>(kRing) * channels, kNaN) {
  assert(!coef_.weights.empty() && coef_.weights.size() < static_cast<std::size_t>(kRing));
  for (double w : coef_.weights)
    total_weight_ += w;
  last_offset_s_ = coef_.first_offset_s + static_cast<int>(coef_.weights.size()) - 1;
}

void MinuteFilter::push(TimeNs time, std::span<const double> values) {
  assert(values.size() == channels_);
  // Nearest whole second (ties up).
  const std::int64_t s = floor_div(time + kNsPerSecond / 2, kNsPerSecond);
  if (have_current_ && s < current_s_) {
    ++out_of_order_;
    return;
  }
  if (have_current_ && s != current_s_) close_second();
  if (!have_current_) {
    if (have_second_ && s <= last_second_) {
      ++out_of_order_;
      return;
    }
    current_s_ = s;
    have_current_ = true;
  }
  for (std::size_t c = 0; c < channels_; ++c)
    if (std::isfinite(values[c])) {
      sum_[c] += values[c];
      ++count_[c];
    }
}

void MinuteFilter::close_second() {
  assert(have_current_);
  push_second(current_s_);
  have_current_ = false;
  std::fill(sum_.begin(), sum_.end(), 0.0);
  std::fill(count_.begin(), count_.end(), 0);
}

void MinuteFilter::push_second(std::int64_t s) {
  if (!have_second_) {
    // The first minute whose window holds this second.
    next_minute_s_ = -floor_div(-(s - last_offset_s_), 60) * 60;
  } else {
    // Every minute whose window ends before s is complete.
    emit_through(s - 1);
    // After a gap longer than the window, skip the minutes that saw no data at all.
    const std::int64_t first_with_s = -floor_div(-(s - last_offset_s_), 60) * 60;
    if (next_minute_s_ < first_with_s) next_minute_s_ = first_with_s;
  }
  const auto slot = static_cast<std::size_t>(((s % kRing) + kRing) % kRing);
  ring_second_[slot] = s;
  for (std::size_t c = 0; c < channels_; ++c)
    ring_value_[slot * channels_ + c] = count_[c] > 0 ? sum_[c] / count_[c] : kNaN;
  last_second_ = s;
  have_second_ = true;
}

// Emits the minutes whose window ends at or before last_complete_s, but only those whose window
// contains a stored second.
void MinuteFilter::emit_through(std::int64_t last_complete_s) {
  while (next_minute_s_ + last_offset_s_ <= last_complete_s) {
    if (next_minute_s_ + coef_.first_offset_s > last_second_) {
      // Beyond the data: nothing stored falls into this or any later window yet.
      break;
    }
    emit_minute(next_minute_s_);
    next_minute_s_ += 60;
  }
}

void MinuteFilter::emit_minute(std::int64_t m) {
  MinuteValue out;
  out.time = m * kNsPerSecond;
  out.value.assign(channels_, kNaN);
  out.weight_present.assign(channels_, 0.0);
  std::vector<double> acc(channels_, 0.0), wsum(channels_, 0.0);
  for (std::size_t n = 0; n < coef_.weights.size(); ++n) {
    const std::int64_t s = m + coef_.first_offset_s + static_cast<std::int64_t>(n);
    const auto slot = static_cast<std::size_t>(((s % kRing) + kRing) % kRing);
    if (ring_second_[slot] != s) continue;
    const double w = coef_.weights[n];
    for (std::size_t c = 0; c < channels_; ++c) {
      const double v = ring_value_[slot * channels_ + c];
      if (!std::isfinite(v)) continue;
      acc[c] += w * v;
      wsum[c] += w;
    }
  }
  for (std::size_t c = 0; c < channels_; ++c) {
    out.weight_present[c] = wsum[c] / total_weight_;
    if (out.weight_present[c] >= min_fraction_ && wsum[c] > 0) out.value[c] = acc[c] / wsum[c];
  }
  ready_.push_back(std::move(out));
}

void MinuteFilter::finish() {
  if (have_current_) close_second();
  if (!have_second_) return;
  while (next_minute_s_ + coef_.first_offset_s <= last_second_) {
    emit_minute(next_minute_s_);
    next_minute_s_ += 60;
  }
}

std::optional<MinuteValue> MinuteFilter::pop() {
  if (ready_head_ >= ready_.size()) {
    ready_.clear();
    ready_head_ = 0;
    return std::nullopt;
  }
  MinuteValue v = std::move(ready_[ready_head_++]);
  if (ready_head_ == ready_.size()) {
    ready_.clear();
    ready_head_ = 0;
  }
  return v;
}

}  // namespace moura
