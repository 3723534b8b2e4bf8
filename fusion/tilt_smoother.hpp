// An exponential average of the accelerometer reading (time constant TiltConfig::smoothing_s), applied
// before the tilt is computed: the tilt of a field station changes over hours, its accelerometer's
// noise from frame to frame. Time comes in with the frames; a gap longer than the time constant, or
// time going back, starts the average afresh.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "core/time.hpp"
#include "fusion/instrument_config.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

class TiltSmoother {
 public:
  explicit TiltSmoother(double time_constant_s) : tau_s_(time_constant_s) {}

  Vector3 push(TimeNs t, const Vector3& acc) {
    if (!(tau_s_ > 0)) return acc;
    const double dt = started_ ? seconds_from_ns(t - last_) : 0;
    if (!started_ || dt <= 0 || dt > tau_s_) {
      mean_ = acc;
      started_ = true;
      count_ = 1;
    } else {
      // A plain mean of the first frames, until it holds about a time constant's worth: the first
      // frame alone would otherwise weigh for minutes.
      if (dt != last_dt_) {  // frames come at a steady rate: one exp per change of rate
        last_dt_ = dt;
        w_ = 1 - std::exp(-dt / tau_s_);
      }
      const double w = std::max(w_, 1.0 / static_cast<double>(++count_));
      for (std::size_t k = 0; k < 3; ++k)
        mean_[k] += w * (acc[k] - mean_[k]);
    }
    last_ = t;
    return mean_;
  }

 private:
  double tau_s_;
  // The state, all of it in serialize() (checkpoints): a new member goes there too. w_ is a cache
  // of last_dt_'s weight, written all the same so that a restored smoother is the same to the bit.
  bool started_ = false;
  std::uint64_t count_ = 0;
  double last_dt_ = -1, w_ = 0;
  TimeNs last_ = 0;
  Vector3 mean_{};

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(started_, count_, last_dt_, w_, last_, mean_);
  }
};

}  // namespace moura
