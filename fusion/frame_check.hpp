// Transmission-error detection and suppression (docs/architecture.md §3; the paper's Table 13 counts them).
//  Whole frame: a line that does not parse or whose CRC fails (counted by `reject_line`), a repeated
//  frame counter, time not increasing. A sequence gap is counted and flagged; the frame is kept.
//  One axis alone: a value beyond the ADC's range, a saturated ADC, a broken SET/RESET symmetry (the
//  common mode (SET + RESET)/2 off its recent median), a spike (the axis's projection p_i, Eq. 18
//  inverted with its coil removed, off its recent median). "Off" is robust: more than k · 1.4826 · MAD over a
//  short window, and more than a floor. A run of consistent rejections is a real step: the window is
//  re-seeded with it.
//  The frame's other channels, TMP1, TMP2, VREG and the accelerometer (its three components together), are
//  screened the same way, each against its own recent median with its own floor: a spike is replaced by
//  that median (FrameVerdict::repair) before the axes are judged and calibrated with it, so that one bad
//  TMP reading cannot move the sensor's projections (Eq. 18 at T), one bad VREG all six axes, or one bad
//  accelerometer reading the smoothed tilt; the minute filter leaves a screened TMP frame out of the
//  minute's temperature (fusion/comparison.cpp). A real step (three consistent frames) re-seeds.
// A small stateful class: push() each frame in order, stats() at any time.
#pragma once

#include <array>
#include <cassert>
#include <cstdint>
#include <string_view>
#include <vector>

#include "core/enum_names.hpp"
#include "fusion/instrument_config.hpp"
#include "fusion/raw_frame.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

enum class AxisReason : int { adc_range = 0, saturated, symmetry, spike };
inline constexpr int kAxisReasonCount = 4;
inline constexpr std::array<std::string_view, kAxisReasonCount> kAxisReasonNames{"adc_range", "saturated",
                                                                                 "symmetry", "spike"};
constexpr std::string_view to_string(AxisReason r) {
  return enum_name(kAxisReasonNames, r);
}

// The frame's channels besides the axes, screened for spikes (counted per channel).
enum class Channel : int { tmp1 = 0, tmp2, vreg, accelerometer };
inline constexpr int kChannelCount = 4;
inline constexpr std::array<const char*, kChannelCount> kChannelNames{"TMP1", "TMP2", "VREG", "ACC"};
// Their scalar components: TMP1, TMP2, VREG, then the accelerometer's x, y, z.
inline constexpr int kChannelComponents = 6;

enum class FrameDrop : int { none = 0, malformed, crc, repeat, time_backwards };
inline constexpr std::array<std::string_view, 5> kFrameDropNames{"none", "malformed", "crc", "repeat",
                                                                 "time_backwards"};
constexpr std::string_view to_string(FrameDrop d) {
  return enum_name(kFrameDropNames, d);
}

struct FrameCheckStats {
  std::uint64_t lines = 0;           // data lines seen (parsed or not)
  std::uint64_t malformed = 0;       // whole frame: a field did not parse
  std::uint64_t crc = 0;             // whole frame: CRC-32 mismatch
  std::uint64_t repeat = 0;          // whole frame: same counter as the frame before
  std::uint64_t time_backwards = 0;  // whole frame: time not after the frame before
  std::uint64_t gaps = 0;            // sequence gaps (events)
  std::uint64_t frames_missing = 0;  // frames lost in those gaps (from the counter)
  std::uint64_t frames = 0;          // frames that passed the whole-frame checks
  std::array<std::array<std::uint64_t, kAxisReasonCount>, kAxisCount> axis{};  // [axis][reason]
  std::array<std::uint64_t, kChannelCount> channel_spikes{};  // [Channel]: frames whose reading was replaced

  // Transmission errors of an axis (Table 13): range, symmetry and spike; saturation is not one.
  std::uint64_t transmission_errors(int axis) const;

  // Checkpoints: every field (a new one goes here too).
  template <class Archive>
  void serialize(Archive& ar) {
    ar(lines, malformed, crc, repeat, time_backwards, gaps, frames_missing, frames, axis, channel_spikes);
  }
};

// The whole-frame drop counters of FrameCheckStats, by name: the four FrameDrop reasons, then the frames
// lost in sequence gaps. The one list for code that stores or reports them one by one.
struct FrameDropCounter {
  std::string_view name;
  std::uint64_t FrameCheckStats::*count;
};
inline constexpr std::array<FrameDropCounter, 5> kFrameDropCounters{{
    {to_string(FrameDrop::malformed), &FrameCheckStats::malformed},
    {to_string(FrameDrop::crc), &FrameCheckStats::crc},
    {to_string(FrameDrop::repeat), &FrameCheckStats::repeat},
    {to_string(FrameDrop::time_backwards), &FrameCheckStats::time_backwards},
    {"frames_missing", &FrameCheckStats::frames_missing},
}};

struct FrameVerdict {
  FrameDrop drop = FrameDrop::none;
  std::uint32_t suppressed = 0;                 // bit i: axis i suppressed as a transmission error
  std::uint32_t saturated = 0;                  // bit i: axis i saturated
  std::uint32_t flags = 0;                      // sample_flag bits (suppressed, saturated, coil active, gap)
  std::array<AxisReason, kAxisCount> reason{};  // why, where a bit is set
  std::uint32_t screened = 0;                   // bit c: channel c (Channel) was a spike, replaced
  // Where screened: the recent median that replaces the reading (TMP1, TMP2, VREG, acc x y z).
  std::array<double, kChannelComponents> replacement{};

  // The frame as the calibrator and the minute filter are to take it: its screened channels replaced.
  void repair(RawFrame& frame) const;
};

// A window of the last n (≤ 63) values with its median kept in a sorted copy, updated by a branch-free
// step a push (fusion/frame_check.cpp): a few ns a push, no allocation.
class RollingMedian {
 public:
  static constexpr int kMaxCapacity = 63;
  explicit RollingMedian(int capacity = 9);
  void push(double v);
  void clear() { size_ = next_ = 0; }
  int size() const { return static_cast<int>(size_); }
  double median() const {  // inline: asked before every push
    assert(size_ > 0);
    const std::size_t n = size_;
    return n % 2 ? sorted_[n / 2] : 0.5 * (sorted_[n / 2 - 1] + sorted_[n / 2]);
  }
  double mad() const;  // median absolute deviation from the median

 private:
  friend class cereal::access;
  // The state (capacity_ is the configuration's): the filled part of the ring and of its sorted
  // copy; slots beyond size_ are never read.
  template <class Archive>
  void serialize(Archive& ar) {
    ar(size_, next_);
    state::require(size_ <= capacity_ && next_ < capacity_ && (size_ == capacity_ || next_ == size_),
                   "rolling median window");
    for (std::size_t i = 0; i < size_; ++i)
      ar(ring_[i], sorted_[i]);
  }

  std::array<double, kMaxCapacity> ring_{}, sorted_{};
  std::size_t capacity_, size_ = 0, next_ = 0;
};

class FrameChecker {
 public:
  explicit FrameChecker(const InstrumentConfig& config);

  // A data line the parser refused (CRC mismatch or malformed).
  void reject_line(bool crc_failed);
  FrameVerdict push(const RawFrame& frame);
  const FrameCheckStats& stats() const { return stats_; }

 private:
  // Dynamic state, all of it written by the serialize() beside it (checkpoints): a new member goes there too.
  struct AxisState {
    RollingMedian output, common_mode;
    double coil = 0;
    std::vector<double> candidate_output, candidate_common;  // consecutive rejected values
    AxisState(int w) : output(w), common_mode(w) {}
    template <class Archive>
    void serialize(Archive& ar) {
      ar(output, common_mode, coil, candidate_output, candidate_common);
    }
  };
  // One channel (TMP1, TMP2, VREG: one component; the accelerometer: three).
  struct ChannelState {
    std::vector<RollingMedian> window;           // one per component
    std::vector<std::vector<double>> candidate;  // per component: consecutive rejected values
    ChannelState(int components, int w)
        : window(static_cast<std::size_t>(components), RollingMedian(w)),
          candidate(static_cast<std::size_t>(components)) {}
    void clear();
    template <class Archive>
    void serialize(Archive& ar) {
      state::fixed_size(ar, window, "frame check channel components");
      state::fixed_size(ar, candidate, "frame check channel components");
    }
  };
  bool off_median(const RollingMedian& w, double v, double floor) const;
  bool reseed(AxisState& s, double output, double common);
  // Screens channel c whose components are values[0..n): true when it is a spike (then replaced).
  bool screen(ChannelState& s, double* values, double floor);

  InstrumentConfig config_;
  // The state from here on, all of it in serialize() (checkpoints): a new member goes there too.
  FrameCheckStats stats_;
  std::vector<AxisState> axes_;         // one per axis (the count is fixed)
  std::vector<ChannelState> channels_;  // one per Channel (the count is fixed)
  bool have_previous_ = false;
  std::uint32_t previous_seq_ = 0;
  TimeNs previous_time_ = 0;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(stats_);
    state::fixed_size(ar, axes_, "frame check axes");
    state::fixed_size(ar, channels_, "frame check channels");
    ar(have_previous_, previous_seq_, previous_time_);
  }
};

}  // namespace moura
