// The service's time. With a real instrument it is the system clock (UTC). With the simulator it is
// simulated time: it starts where the simulation starts and runs `speed` times faster than the wall
// clock, so a sped-up demo fetches, stores and reports as a station would over the same span. When
// reprocessing (`moura reprocess`) it is the data's time: what the fusion thread last set, the newest
// frame's time, so nothing depends on the wall clock.
#pragma once

#include <chrono>

#include "core/time.hpp"

namespace moura {

// The host's clock (UTC), whatever the service's clock is.
inline TimeNs host_utc_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

class ServiceClock {
 public:
  // The system clock.
  ServiceClock() = default;
  // Simulated: `origin` now, then `speed` times the wall clock.
  ServiceClock(TimeNs origin, double speed)
      : simulated_(true), origin_(origin), speed_(speed), start_(std::chrono::steady_clock::now()) {}

  // The data's time, set by the one thread that reads it (set_data_time).
  static ServiceClock data_driven(TimeNs origin) {
    ServiceClock c;
    c.data_ = true;
    c.origin_ = origin;
    return c;
  }
  void set_data_time(TimeNs t) { origin_ = t; }
  bool data_driven() const { return data_; }

  TimeNs now() const {
    if (data_) return origin_;
    if (!simulated_) return host_utc_ns();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    return origin_ + ns_from_seconds(wall * speed_);
  }
  // Wall seconds that `service_s` seconds of this clock take.
  double wall_seconds(double service_s) const { return service_s / speed_; }
  double speed() const { return speed_; }
  bool simulated() const { return simulated_; }

 private:
  bool simulated_ = false;
  bool data_ = false;
  TimeNs origin_ = 0;
  double speed_ = 1;
  std::chrono::steady_clock::time_point start_{};
};

}  // namespace moura
