// The reference thread (docs/service.md): polls the reference observatory through ReferenceSync (which
// has the store keep its minutes), publishes each new minute on ReferenceMinute, and keeps it for the
// fusion thread, which takes it into the comparison.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "intermagnet/reference_client.hpp"
#include "service/clock.hpp"
#include "service/dds/samples.hpp"
#include "service/station_config.hpp"
#include "service/store.hpp"

namespace moura {

class ReferencePoller {
 public:
  // Reads the fetch cursors from its own connection to the store at `store_path`; writes through
  // `writer`. `writer`, `dds` and `clock` outlive it.
  ReferencePoller(std::string store_path, std::string observatory, ReferenceSettings settings,
                  const ServiceClock& clock, StoreWriter& writer, dds::Publisher& dds);
  ~ReferencePoller();
  ReferencePoller(const ReferencePoller&) = delete;
  ReferencePoller& operator=(const ReferencePoller&) = delete;

  void start();
  // Cancels a fetch in progress and joins the thread. Idempotent.
  void stop();

  ReferenceSettings settings() const;
  // The client starts again with `next` after the poll in progress.
  void reconfigure(const ReferenceSettings& next);

  // The minutes received since the last take, in the order received.
  std::vector<intermagnet::ReferenceMinute> take();
  struct Counters {
    std::uint64_t minutes = 0, requests = 0, failures = 0;
  };
  Counters counters() const;
  // The last poll's error while fetches fail ("" once one succeeds).
  std::string fetch_error() const;

 private:
  void run();
  // One client with the settings of the moment, until they change or the poller stops.
  void poll_with(const ReferenceSettings& rs, Store& reader);
  // False when stopped meanwhile.
  bool wait_wall(double seconds);

  const std::string store_path_, observatory_;
  const ServiceClock& clock_;
  StoreWriter& writer_;
  dds::Publisher& dds_;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::atomic<bool> stopping_{false};
  ReferenceSettings settings_;
  bool changed_ = false;
  std::vector<intermagnet::ReferenceMinute> queue_;
  std::string fetch_error_;
  Counters counters_;
  std::thread thread_;
};

}  // namespace moura
