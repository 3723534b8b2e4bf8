#include "service/sim_source.hpp"

#include <algorithm>
#include <cmath>
#include <thread>

#include "fusion/reference_field.hpp"

namespace moura {

SimulatorSource::SimulatorSource(const InstrumentConfig& truth, const SimulatorConfig& sim, TimeNs first,
                                 const ServiceClock& clock, std::uint32_t first_seq)
    : sim_(sim), simulator_(truth, sim), clock_(clock), first_(first), step_ns_(1e9 / sim.rate_hz) {
  simulator_.set_next_seq(first_seq);
}

input::Status SimulatorSource::next(std::string& line, double timeout_s) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  while (pending_.empty()) {
    const TimeNs t = first_ + static_cast<TimeNs>(std::llround(static_cast<double>(k_) * step_ns_));
    const TimeNs now = clock_.now();
    if (t > now) {
      const auto wait = std::chrono::duration<double>(clock_.wall_seconds(seconds_from_ns(t - now)));
      const Clock::time_point until =
          std::min(deadline, Clock::now() + std::chrono::duration_cast<Clock::duration>(wait));

      std::this_thread::sleep_until(until);
      if (until >= deadline && clock_.now() < t) return input::Status::timeout;
      continue;
    }
    ++k_;
    const SimulatedFrame f = simulator_.next(t, synthetic_field(sim_.field, t));
    buf_.clear();
    simulator_.append_lines(buf_, f);  // none when lost, two when repeated
    std::size_t start = 0;
    while (start < buf_.size()) {
      const std::size_t end = buf_.find('\n', start);
      pending_.push_back(buf_.substr(start, end - start));
      start = end == std::string::npos ? buf_.size() : end + 1;
    }
  }
  line = std::move(pending_.front());
  pending_.pop_front();
  return input::Status::line;
}

}  // namespace moura
