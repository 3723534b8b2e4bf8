// Clock offset of the MOURA stream against the reference (docs/architecture.md §1, aligner): the lag of the
// peak of the cross-correlation of the two series' first differences, refined below one sample by
// interpolating the peak (see PeakInterpolation). First differences, because the field's level, the offsets
// and the daily variation would otherwise dominate the correlation and smear its peak over hours.
//
// Sign: offset_s > 0 when MOURA's clock is ahead (an event at true time τ is stamped τ + offset);
// correct by subtracting offset_s from MOURA's times.
//
// Streaming: push() pairs on a common regular grid (the aligner's minutes, or seconds), in time
// order, NaN where a value is absent. O(max_lag) per sample, memory O(max_lag); an optional
// forgetting time makes it follow a drifting clock.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/time.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

// How the peak is placed between lags. `phase` (the default) fits the slope of the cross-spectrum's
// phase over the lags symmetric about the integer peak: exact for a delayed band-limited signal.
// `parabolic` and `gaussian` fit three points; at one-minute resolution the peak of differenced
// data is about one lag wide and they pull the estimate toward the integer lag (measured: they
// return ≈ 0.3 of an injected offset of a few seconds — docs/comparison.md).
enum class PeakInterpolation { phase, parabolic, gaussian };

struct ClockOffsetOptions {
  TimeNs step = kNsPerMinute;  // the grid
  int max_lag = 20;            // samples each way; the phase fit needs the width (5 was too few at minutes)
  double forgetting_samples = 0;  // e-folding memory in samples; 0 = everything
  PeakInterpolation interpolation = PeakInterpolation::phase;
  double min_peak_correlation = 0.3;
  // The phase fit's band, cycles per sample. Below ≈ 1/(2·max_lag) the truncated correlation does
  // not resolve the spectrum; above ≈ 0.2 the minute data are aliased (the INTERMAGNET filter
  // passes 70 % at the Nyquist frequency) and a delay of minute values made by interpolation is
  // no delay at all. Measured trade-off in docs/comparison.md.
  double phase_min_frequency = 0.02, phase_max_frequency = 0.2;
};

struct ClockOffsetResult {
  bool valid = false;
  std::string reason;
  double offset_s = 0;
  int peak_lag = 0;                 // samples (of the reference relative to MOURA)
  double sub_sample = 0;            // the interpolated fraction, in samples
  double peak_correlation = 0;      // normalised, at peak_lag
  std::size_t n = 0;                // difference pairs at lag 0
  std::vector<double> correlation;  // at lags −max_lag … +max_lag
};

class ClockOffsetEstimator {
 public:
  explicit ClockOffsetEstimator(ClockOffsetOptions options = {});
  void push(TimeNs time, double moura, double reference);
  ClockOffsetResult result() const;

 private:
  ClockOffsetOptions o_;
  std::size_t width_;  // 2·max_lag + 1
  // The state from here on (but decay_, the options'), all of it in serialize() (checkpoints): a new
  // member goes there too.
  bool have_origin_ = false;
  TimeNs origin_ = 0;
  std::int64_t last_k_ = 0;
  double last_a_ = 0, last_b_ = 0;
  bool last_valid_ = false;
  // Differences of the last width_ grid points, indexed by k mod width_ (NaN where absent).
  std::vector<double> da_, db_;
  std::vector<std::int64_t> tag_;
  std::vector<double> sab_, saa_, sbb_, n_;  // per lag
  double decay_ = 1;
  void add_difference(std::int64_t k, double da, double db);

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(have_origin_, origin_, last_k_, last_a_, last_b_, last_valid_);
    for (std::vector<double>* v : {&da_, &db_, &sab_, &saa_, &sbb_, &n_})
      state::fixed_size(ar, *v, "clock offset lags");
    state::fixed_size(ar, tag_, "clock offset lags");
  }
};

}  // namespace moura
