// The built-in simulator as an instrument input: raw frame lines (CSV v1) of the synthetic field
// ([simulator] field, with its storm) through the instrument model, at the frame rate of
// [simulator] rate_hz in the service's clock (real time, or sped up with input.speed).
#pragma once

#include <deque>
#include <memory>
#include <string>

#include "fusion/instrument_config.hpp"
#include "fusion/simulator.hpp"
#include "service/clock.hpp"
#include "service/input.hpp"

namespace moura {

class SimulatorSource : public input::LineSource {
 public:
  // Frames at first, first + 1/rate, ...; `truth` is the instrument the frames come from (the
  // calibration itself unless a demo wants a known difference to find).
  SimulatorSource(const InstrumentConfig& truth, const SimulatorConfig& sim, TimeNs first,
                  const ServiceClock& clock, std::uint32_t first_seq = 0);
  input::Status next(std::string& line, double timeout_s) override;
  std::string error() const override { return {}; }
  std::string name() const override { return "simulator"; }

 private:
  SimulatorConfig sim_;
  Simulator simulator_;
  const ServiceClock& clock_;
  TimeNs first_;
  double step_ns_;
  std::uint64_t k_ = 0;
  std::deque<std::string> pending_;
  std::string buf_;
};

}  // namespace moura
