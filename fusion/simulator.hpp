// The instrument model run forwards (docs/architecture.md §4): a field in the station frame and the
// temperatures become the raw frame the instrument would send, with the noise of Table 2 (0.85 nT/√Hz at 0.5
// Hz, single samples: σ = 0.85 · √(rate/2) nT in each m_i), ADC quantisation, the offset coils engaged above
// the nominal range (Table 2: ±65 µT, extended to ±130 µT), and transmission errors at the configured rates
// (default Table 13's). The "true" instrument is a config of its own. Seeded: the same config, seed and field
// give the same frames.
#pragma once

#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "fusion/instrument_config.hpp"
#include "fusion/raw_frame.hpp"

namespace moura {

struct SimulatedFrame {
  RawFrame frame;
  Vector3 field{};              // the true field, station frame (nT)
  std::uint32_t corrupted = 0;  // bit i: a transmission error was put into axis i
  bool crc_damaged = false;     // the line is damaged after its CRC was computed
  bool repeated = false;        // the line is sent twice
  bool lost = false;            // the frame never arrives (its counter is skipped)
};

class Simulator {
 public:
  Simulator(const InstrumentConfig& truth, const SimulatorConfig& sim);

  // The frame at time t (frames must come in time order). `temperatures` (TMP1, TMP2) override the
  // daily model.
  SimulatedFrame next(TimeNs t, const Vector3& field_station,
                      std::optional<std::pair<double, double>> temperatures = std::nullopt);

  // The daily temperature model of sensor s (0, 1), noise-free.
  double model_temperature(int sensor, TimeNs t) const;

  // Appends the frame as CSV v1 lines: none if lost, two if repeated, a damaged byte if so.
  void append_lines(std::string& out, const SimulatedFrame& f);

  const Eigen::Matrix3d& box_to_station() const { return box_to_station_; }
  // The frame counter of the next frame (a service that restarts goes on counting where it stopped).
  void set_next_seq(std::uint32_t seq) { seq_ = seq; }

 private:
  InstrumentConfig truth_;
  SimulatorConfig sim_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  std::array<Eigen::Matrix3d, 2> axes_;
  Eigen::Matrix3d box_to_station_, station_to_box_;
  Vector3 acc_level_{};
  double noise_nt_ = 0;
  std::uint32_t seq_ = 0;
  std::array<double, kAxisCount> coil_{};
  // Confounders (issue 16): their own random stream, so that turning one on leaves the noise as it was.
  bool confounded_ = false;
  std::mt19937_64 confounder_rng_;
  Eigen::Matrix3d scale_skew_ = Eigen::Matrix3d::Identity();
  bool have_site_base_ = false;
  Vector3 site_base_{};                // the first field: the site factor scales the variation from it
  std::array<double, 2> lagged_{};     // the lagged temperature of each sensor (sensor or TMP)
  std::array<double, 2> lag_input_{};  // the lag's previous input
  TimeNs last_t_ = 0;
  bool have_last_ = false;
  std::int64_t cloud_day_ = INT64_MIN;
  struct Cloud {
    TimeNs start;
    double depth_c;
  };
  std::vector<Cloud> clouds_;
  double cloud_offset(TimeNs t);
};

}  // namespace moura
