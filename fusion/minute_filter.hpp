// One-second → one-minute filter of INTERMAGNET (docs/architecture.md §1, §7): a 91-tap Gaussian centred on
// the minute, weights renormalised over missing seconds, no value when less than 90 % of the
// window's weight is present.
//
// Streaming contract: push() samples in time order (any rate ≥ 1 Hz, several channels, NaN where a
// channel is absent); pop() the minutes as soon as their window has closed; finish() at the end
// of the stream releases the minutes whose window was cut short. O(channels) per sample, memory
// bounded by the window (128 seconds).
//
// Faster than 1 Hz: each sample is assigned to its nearest whole second and the samples of a
// second are averaged (a boxcar of 1 s centred on the second). INTERMAGNET prescribes a filter to
// one-second values; the boxcar is our choice because the minute Gaussian (σ ≈ 16 s) removes what
// the boxcar's side lobes let through to well below the instrument's noise, and it keeps the
// reduction O(1) without a second filter state. At exactly 1 Hz it is the identity (and a 1 Hz
// stream stamped off the whole second is moved by at most 0.5 s).
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/time.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

// Weights at whole-second offsets first_offset_s, first_offset_s+1, ... from the minute.
struct FilterCoefficients {
  std::vector<double> weights;
  int first_offset_s = -45;
  std::string source;

  // The standard INTERMAGNET filter: 91 symmetric taps, offsets −45 … +45 s (INTERMAGNET Technical
  // Reference Manual, appendix "Filter Coefficients", one-second column; the same numbers as
  // shared/reference/intermagnet-filter-1s-to-1min.csv).
  static FilterCoefficients intermagnet();
  // A Gaussian window of `taps` taps with standard deviation sigma_s, whose peak sits at
  // centre_offset_s from the minute (offsets start at −(taps−1)/2). A periodic scipy window of 91
  // taps and σ = 15.8734 s is this with centre_offset_s = +0.5 (USGS geomag-algorithms' filter).
  static FilterCoefficients gaussian(int taps, double sigma_s, double centre_offset_s);
};

struct MinuteValue {
  TimeNs time = 0;                     // the minute, on the minute
  std::vector<double> value;           // per channel, NaN when < 90 % of the weight was present
  std::vector<double> weight_present;  // per channel, fraction of the window's weight present
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, MinuteValue& v) {
  ar(v.time, v.value, v.weight_present);
}

class MinuteFilter {
 public:
  explicit MinuteFilter(std::size_t channels,
                        FilterCoefficients coefficients = FilterCoefficients::intermagnet(),
                        double min_weight_fraction = 0.9);

  // A sample; values.size() == channels. Samples older than the current second are counted in
  // out_of_order() and ignored.
  void push(TimeNs time, std::span<const double> values);
  // The end of the stream: closes the current second and releases the remaining minutes.
  void finish();
  std::optional<MinuteValue> pop();

  std::size_t channels() const { return channels_; }
  std::size_t out_of_order() const { return out_of_order_; }

 private:
  static constexpr std::int64_t kRing = 128;  // seconds held; more than the 91-tap window
  void close_second();
  void push_second(std::int64_t second);
  void emit_through(std::int64_t last_minute_s);
  void emit_minute(std::int64_t minute_s);

  std::size_t channels_;
  FilterCoefficients coef_;
  double total_weight_ = 0;
  double min_fraction_;
  int last_offset_s_ = 0;  // first_offset_s + taps − 1
  // The state from here on, all of it in serialize() (checkpoints): a new member goes there too.
  // The second being reduced.
  std::int64_t current_s_ = 0;
  bool have_current_ = false;
  std::vector<double> sum_;
  std::vector<int> count_;
  // One-second values: ring indexed by second mod kRing, tagged with their second.
  std::vector<std::int64_t> ring_second_;
  std::vector<double> ring_value_;  // kRing × channels
  std::int64_t last_second_ = 0;
  bool have_second_ = false;
  std::int64_t next_minute_s_ = 0;  // the next minute not yet emitted (seconds since epoch)
  std::size_t out_of_order_ = 0;
  std::vector<MinuteValue> ready_;
  std::size_t ready_head_ = 0;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(current_s_, have_current_);
    state::fixed_size(ar, sum_, "minute filter channels");
    state::fixed_size(ar, count_, "minute filter channels");
    state::fixed_size(ar, ring_second_, "minute filter ring");
    state::fixed_size(ar, ring_value_, "minute filter ring");
    ar(last_second_, have_second_, next_minute_s_, out_of_order_, ready_, ready_head_);
    state::require(ready_head_ <= ready_.size(), "minute filter queue");
  }
};

}  // namespace moura
