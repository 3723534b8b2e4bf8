#include "fusion/frame_check.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "fusion/calibrated_sample.hpp"
#include "fusion/instrument_model.hpp"

namespace moura {

std::uint64_t FrameCheckStats::transmission_errors(int a) const {
  const auto& r = axis[static_cast<std::size_t>(a)];
  return r[static_cast<std::size_t>(AxisReason::adc_range)] +
         r[static_cast<std::size_t>(AxisReason::symmetry)] + r[static_cast<std::size_t>(AxisReason::spike)];
}

RollingMedian::RollingMedian(int capacity)
    : capacity_(static_cast<std::size_t>(std::clamp(capacity, 1, kMaxCapacity))) {}

namespace {

// The full window's step: `sorted` (n values, ascending) loses its first value equal to `old` and takes
// v. Branch-free: the values are noise, so a loop that stops at v's place (or a binary search) costs a
// mispredicted branch or two a push, more than comparing every value. With N a constant (the default
// window) the loops unroll.
//   v goes where the insertion after the removal put it (the implementation this replaced): after the
// values equal to it when it is below `old`, before them otherwise. Only +0 and -0 compare equal
// without being the same double (NaN is never pushed), and a median may be either: so the arrangement
// is kept exactly, checked against the old implementation in frame_check_test.cpp.
template <std::size_t N>
void replace_sorted(double* sorted, std::size_t n, double old, double v) {
  if constexpr (N != 0) n = N;
  std::size_t k = 0, less = 0, not_above = 0;  // k: where `old` is (the first of its equals)
#pragma GCC unroll 16
  for (std::size_t i = 0; i < n; ++i) {
    const double s = sorted[i];
    k += static_cast<std::size_t>(s < old);
    less += static_cast<std::size_t>(s < v);
    not_above += static_cast<std::size_t>(s <= v);
  }
  std::size_t equal = not_above - less;
  // Among the n − 1 values left once sorted[k] (== old) is out.
  less -= static_cast<std::size_t>(old < v);
  equal -= static_cast<std::size_t>(old == v);
  const std::size_t pos = less + (v < old ? equal : 0);
  // sorted[j] = the left values' j-th for j < pos, v at pos, their (j − 1)-th after; the left values'
  // i-th is sorted[i] below k, sorted[i + 1] from k on. From a copy u (u[i + 1] = sorted[i]) by an
  // index made of comparisons: a load a slot, no branch on the values.
  std::array<double, RollingMedian::kMaxCapacity + 1> u;
  u[0] = 0;
#pragma GCC unroll 16
  for (std::size_t i = 0; i < n; ++i)
    u[i + 1] = sorted[i];
#pragma GCC unroll 16
  for (std::size_t j = 0; j < n; ++j) {
    const auto below = static_cast<std::size_t>(j < pos);
    // j < pos: j + 1 + (j >= k); j >= pos: j + (j > k) (at j == pos, overwritten by v below).
    sorted[j] = u[j + below + static_cast<std::size_t>(j + below > k)];
  }
  sorted[pos] = v;
}

}  // namespace

void RollingMedian::push(double v) {
  const std::size_t n = size_;
  if (n < capacity_) {  // filling: v after every value <= v
    std::size_t pos = 0;
    for (std::size_t i = 0; i < n; ++i)
      pos += static_cast<std::size_t>(sorted_[i] <= v);
    for (std::size_t j = n; j > pos; --j)  // predictable: only while the window fills
      sorted_[j] = sorted_[j - 1];
    sorted_[pos] = v;
    ++size_;
  } else if (n == 9) {  // the configuration's default window
    replace_sorted<9>(sorted_.data(), n, ring_[next_], v);
  } else {
    replace_sorted<0>(sorted_.data(), n, ring_[next_], v);
  }
  ring_[next_] = v;
  next_ = next_ + 1 == capacity_ ? 0 : next_ + 1;  // not %: a division a push
}

double RollingMedian::mad() const {
  const double med = median();
  std::array<double, kMaxCapacity> dev{};
  const std::size_t n = size_;
  for (std::size_t i = 0; i < n; ++i)
    dev[i] = std::abs(sorted_[i] - med);
  const auto mid = dev.begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(dev.begin(), mid, dev.begin() + static_cast<std::ptrdiff_t>(n));
  if (n % 2) return *mid;
  return 0.5 * (*mid + *std::max_element(dev.begin(), mid));
}

void FrameVerdict::repair(RawFrame& f) const {
  if (screened == 0) return;
  const auto is = [&](Channel c) { return (screened >> static_cast<int>(c)) & 1u; };
  if (is(Channel::tmp1)) f.tmp1 = replacement[0];
  if (is(Channel::tmp2)) f.tmp2 = replacement[1];
  if (is(Channel::vreg)) f.vreg = replacement[2];
  if (is(Channel::accelerometer))
    for (std::size_t k = 0; k < 3; ++k)
      f.acc[k] = replacement[3 + k];
}

void FrameChecker::ChannelState::clear() {
  for (RollingMedian& w : window)
    w.clear();
  for (std::vector<double>& c : candidate)
    c.clear();
}

FrameChecker::FrameChecker(const InstrumentConfig& config) : config_(config) {
  axes_.reserve(kAxisCount);
  for (int a = 0; a < kAxisCount; ++a)
    axes_.emplace_back(config_.frame_check.window);
  channels_.reserve(kChannelCount);
  for (int c = 0; c < kChannelCount; ++c)
    channels_.emplace_back(c == static_cast<int>(Channel::accelerometer) ? 3 : 1, config_.frame_check.window);
}

void FrameChecker::reject_line(bool crc_failed) {
  ++stats_.lines;
  ++(crc_failed ? stats_.crc : stats_.malformed);
}

bool FrameChecker::off_median(const RollingMedian& w, double v, double floor) const {
  if (w.size() < config_.frame_check.warmup) return false;
  const double dev = std::abs(v - w.median());
  if (dev <= floor) return false;  // most frames stop here: no MAD needed
  return dev > config_.frame_check.spike_threshold_mad * 1.4826 * w.mad();
}

bool FrameChecker::reseed(AxisState& s, double output, double common) {
  s.candidate_output.push_back(output);
  s.candidate_common.push_back(common);
  if (static_cast<int>(s.candidate_output.size()) < config_.frame_check.reseed_frames) return false;
  const auto spread = [](const std::vector<double>& v) {
    const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
    return *hi - *lo;
  };
  // Garbage is not consistent with itself; a real step is (within the noise floor).
  const bool consistent = spread(s.candidate_output) <= 2 * config_.frame_check.spike_floor_nt &&
                          spread(s.candidate_common) <= 2 * config_.frame_check.symmetry_floor_counts;
  if (!consistent) {
    s.candidate_output.erase(s.candidate_output.begin());
    s.candidate_common.erase(s.candidate_common.begin());
    return false;
  }
  s.output.clear();
  s.common_mode.clear();
  for (double v : s.candidate_output)
    s.output.push(v);
  for (double v : s.candidate_common)
    s.common_mode.push(v);
  s.candidate_output.clear();
  s.candidate_common.clear();
  return true;
}

bool FrameChecker::screen(ChannelState& s, double* values, double floor) {
  const std::size_t n = s.window.size();
  bool off = false, finite = true;
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(values[k])) {
      finite = false;
      off = true;
    } else if (off_median(s.window[k], values[k], floor)) {
      off = true;
    }
  }
  if (!off) {
    for (std::size_t k = 0; k < n; ++k) {
      s.window[k].push(values[k]);
      s.candidate[k].clear();
    }
    return false;
  }
  if (finite) {
    for (std::size_t k = 0; k < n; ++k)
      s.candidate[k].push_back(values[k]);
    if (static_cast<int>(s.candidate[0].size()) >= config_.frame_check.reseed_frames) {
      // A real step is consistent with itself (within the noise floor); garbage is not.
      bool consistent = true;
      for (std::size_t k = 0; k < n; ++k) {
        const auto [lo, hi] = std::minmax_element(s.candidate[k].begin(), s.candidate[k].end());
        consistent = consistent && *hi - *lo <= 2 * floor;
      }
      if (consistent) {  // re-seeded: this frame is in the new window, and taken as it is
        for (std::size_t k = 0; k < n; ++k) {
          s.window[k].clear();
          for (double v : s.candidate[k])
            s.window[k].push(v);
          s.candidate[k].clear();
        }
        return false;
      }
      for (std::size_t k = 0; k < n; ++k)
        s.candidate[k].erase(s.candidate[k].begin());
    }
  }
  // Replaced by the recent median; with no history at all a reading that is not a number stays (the
  // axes it feeds are then suppressed as spikes).
  for (std::size_t k = 0; k < n; ++k)
    if (s.window[k].size() > 0) values[k] = s.window[k].median();
  return true;
}

FrameVerdict FrameChecker::push(const RawFrame& f) {
  ++stats_.lines;
  FrameVerdict v;
  if (have_previous_) {
    if (f.seq == previous_seq_) {
      ++stats_.repeat;
      v.drop = FrameDrop::repeat;
      return v;
    }
    if (f.time <= previous_time_) {
      ++stats_.time_backwards;
      v.drop = FrameDrop::time_backwards;
      return v;
    }
    const std::uint32_t step = f.seq - previous_seq_;  // modulo 2³²: the counter wraps
    if (step != 1) {
      ++stats_.gaps;
      v.flags |= sample_flag::kSequenceGap;
      // A counter that went back (an instrument restart) says nothing about how many were lost.
      if (step < (1u << 31)) stats_.frames_missing += step - 1;
      if (step > static_cast<std::uint32_t>(config_.frame_check.window)) {
        for (AxisState& s : axes_) {  // the history is too old to judge the new frames by
          s.output.clear();
          s.common_mode.clear();
          s.candidate_output.clear();
          s.candidate_common.clear();
        }
        for (ChannelState& s : channels_)
          s.clear();
      }
    }
  }
  have_previous_ = true;
  previous_seq_ = f.seq;
  previous_time_ = f.time;
  ++stats_.frames;

  const FrameCheckConfig& fc = config_.frame_check;
  // The other channels first: the axes are judged (and calibrated) with their screened values.
  std::array<double, kChannelComponents> value{f.tmp1, f.tmp2, f.vreg, f.acc[0], f.acc[1], f.acc[2]};
  const std::array<double, kChannelCount> floor{fc.temperature_floor_c, fc.temperature_floor_c,
                                                fc.vreg_floor_v, fc.accelerometer_floor_g};
  const std::array<std::size_t, kChannelCount> first{0, 1, 2, 3};
  for (std::size_t c = 0; c < static_cast<std::size_t>(kChannelCount); ++c) {
    if (!screen(channels_[c], value.data() + first[c], floor[c])) continue;
    v.screened |= 1u << c;
    v.flags |= sample_flag::screened(static_cast<int>(c));
    ++stats_.channel_spikes[c];
  }
  v.replacement = value;
  const double tmp1 = value[0], tmp2 = value[1], vreg = value[2];
  const double scale = config_.adc_scale_nt_v_per_count / (2 * vreg);
  // An axis without the history to judge it by (the first frames of a file, or after a long gap) is judged
  // against the other axes of the same frame: a transmission error replaces SET or RESET alone, so it moves
  // that axis's common mode (SET + RESET)/2 far from the bridge offsets the other axes share.
  // Only an axis in its warm-up needs it: made on the first such axis of the frame (most frames have none).
  std::array<double, kAxisCount> common_now{};
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i)
    common_now[i] = 0.5 * (f.set[i] + f.reset[i]);
  bool have_cm = false;
  double cm_median = 0, cm_limit = 0;
  const auto off_the_other_axes = [&](std::size_t i) {
    if (!have_cm) {
      const auto median = [](std::array<double, kAxisCount> a) {
        std::sort(a.begin(), a.end());
        return 0.5 * (a[kAxisCount / 2 - 1] + a[kAxisCount / 2]);
      };
      std::array<double, kAxisCount> dev{};
      cm_median = median(common_now);
      for (std::size_t j = 0; j < static_cast<std::size_t>(kAxisCount); ++j)
        dev[j] = std::abs(common_now[j] - cm_median);
      cm_limit = std::max(fc.symmetry_floor_counts, fc.spike_threshold_mad * 1.4826 * median(dev));
      have_cm = true;
    }
    return !(std::abs(common_now[i] - cm_median) <= cm_limit);
  };
  for (int a = 0; a < kAxisCount; ++a) {
    const auto i = static_cast<std::size_t>(a);
    AxisState& s = axes_[i];
    const double set = f.set[i], reset = f.reset[i];
    if (f.coil[i] != 0) v.flags |= sample_flag::coil_active(a);
    if (f.coil[i] != s.coil) {  // a new coil command moves the output: start its history afresh
      s.output.clear();
      s.candidate_output.clear();
      s.candidate_common.clear();
      s.coil = f.coil[i];
    }
    AxisReason reason;
    bool bad = true;
    const double worst = std::max(std::abs(set), std::abs(reset));
    if (worst > config_.adc_limit_counts) {
      reason = AxisReason::adc_range;
    } else if (worst >= config_.saturation_counts) {
      reason = AxisReason::saturated;
    } else {
      // Judged on the projection p_i (Eq. 18 inverted at TMP_s), not on the raw output: the coil
      // constant's and the offset's drifts with temperature would otherwise look like a moving level.
      const AxisTerms k = axis_terms(config_.sensor[i / 3], static_cast<int>(i % 3), i < 3 ? tmp1 : tmp2);
      const double output = (scale * (set - reset) - k.coil_constant * f.coil[i] + k.offset_nt) / k.gain;
      const double common = 0.5 * (set + reset);
      if (!std::isfinite(output)) {  // a temperature reading so wild that Eq. 18's gain term vanishes
        reason = AxisReason::spike;
      } else if (s.common_mode.size() < fc.warmup && off_the_other_axes(i)) {
        reason = AxisReason::symmetry;  // in the warm-up: off the frame's other axes (above)
      } else if (off_median(s.common_mode, common, fc.symmetry_floor_counts)) {
        reason = AxisReason::symmetry;
      } else if (off_median(s.output, output, fc.spike_floor_nt)) {
        reason = AxisReason::spike;
      } else {
        bad = false;
      }
      if (bad) {
        if (std::isfinite(output))
          bad = !reseed(s, output, common);  // re-seeding puts this frame in the window too
      } else {
        s.output.push(output);
        s.common_mode.push(common);
        s.candidate_output.clear();
        s.candidate_common.clear();
      }
    }
    if (!bad) continue;
    ++stats_.axis[i][static_cast<std::size_t>(reason)];
    v.reason[i] = reason;
    if (reason == AxisReason::saturated) {
      v.saturated |= 1u << a;
      v.flags |= sample_flag::saturated(a);
    } else {
      v.suppressed |= 1u << a;
      v.flags |= sample_flag::suppressed(a);
    }
  }
  return v;
}

}  // namespace moura
