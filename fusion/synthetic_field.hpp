// A seeded synthetic geomagnetic field at one station (X north, Y east, Z down, nT), for tests and
// benchmarks of the comparison: a main field, a quiet daily variation (Sq) that changes a little
// from day to day, noise, and storms with a sudden commencement, a main phase and a recovery.
// Deterministic for a given seed (std::mt19937_64 with libstdc++'s distributions).
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

#include "core/time.hpp"

namespace moura {

struct SyntheticStorm {
  TimeNs onset = 0;              // sudden commencement (or the start of the main phase)
  double sc_amplitude_nt = 20;   // step in H at the onset (0: a gradual storm)
  double main_phase_h = 6;       // hours from onset to the minimum
  double delta_h_min_nt = -150;  // ΔH at the minimum
  double recovery_h = 12;        // e-folding time of the recovery
};

struct SyntheticFieldOptions {
  double x0 = 27000, y0 = -500, z0 = 35000;         // main field, nT (roughly SPT)
  double sq_x_nt = 30, sq_y_nt = 15, sq_z_nt = 10;  // Sq amplitudes
  double sq_day_to_day = 0.15;                      // relative change of the Sq amplitude from day to day
  double noise_nt = 0.3;                            // white noise per sample
  double walk_nt_per_sqrt_h = 1.0;                  // slow random walk (pulsations, irregular activity)
  std::vector<SyntheticStorm> storms{};
  std::uint64_t seed = 1;
};

struct FieldSample {
  TimeNs time;
  double x, y, z;
};

class SyntheticField {
 public:
  explicit SyntheticField(SyntheticFieldOptions options);
  // Samples at start, start+step, ... (n of them); continues the random state between calls.
  std::vector<FieldSample> generate(TimeNs start, TimeNs step, std::size_t n);
  // The noise-free storm ΔH at t (what a perfect baseline would give).
  double storm_delta_h(TimeNs t) const;

 private:
  SyntheticFieldOptions o_;
  std::mt19937_64 rng_;
  double walk_x_ = 0, walk_y_ = 0, walk_z_ = 0;
  std::int64_t day_ = INT64_MIN;
  double day_scale_ = 1;
};

}  // namespace moura
