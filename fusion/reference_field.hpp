// The simulator's "true" field in the station frame (north, east, down, nT): either a reference series
// (an observatory's samples, interpolated linearly to the frame times) or a synthetic quiet day with an
// optional storm. Pure: the samples come in as values.
#pragma once

#include <optional>
#include <vector>

#include "core/time.hpp"
#include "fusion/instrument_config.hpp"

namespace moura {

struct ReferenceSample {
  TimeNs time = 0;
  Vector3 b{};  // north, east, down (nT); NaN where absent
};

class ReferenceSeries {
 public:
  // Samples in increasing time order (a sample at or before the one before is passed over).
  explicit ReferenceSeries(std::vector<ReferenceSample> samples);
  // Linear interpolation between the two samples around t; nullopt outside the series or where
  // either neighbour is absent (a gap is never bridged by guessing).
  std::optional<Vector3> at(TimeNs t) const;
  bool empty() const { return samples_.empty(); }
  TimeNs first() const { return samples_.front().time; }
  TimeNs last() const { return samples_.back().time; }

 private:
  std::vector<ReferenceSample> samples_;
  mutable std::size_t hint_ = 0;  // the frames come in time order: search from the last position
};

// A quiet-day Sq variation (X largest around the configured hour, ±sq_amplitude) on the main field,
// plus, when configured, a storm: sudden commencement, a linear main phase, an exponential recovery,
// applied along H.
Vector3 synthetic_field(const SyntheticFieldConfig& config, TimeNs t);

}  // namespace moura
