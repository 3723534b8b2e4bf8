#include "service/reference_poller.hpp"

#include <map>

#include <spdlog/spdlog.h>

#include "service/reference_sync.hpp"

namespace moura {

namespace im = intermagnet;

ReferencePoller::ReferencePoller(std::string store_path, std::string observatory, ReferenceSettings settings,
                                 const ServiceClock& clock, StoreWriter& writer, dds::Publisher& dds)
    : store_path_(std::move(store_path)),
      observatory_(std::move(observatory)),
      clock_(clock),
      writer_(writer),
      dds_(dds),
      settings_(std::move(settings)) {}

ReferencePoller::~ReferencePoller() {
  stop();
}

void ReferencePoller::start() {
  thread_ = std::thread([this] { run(); });
}

void ReferencePoller::stop() {
  {
    std::lock_guard l(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

ReferenceSettings ReferencePoller::settings() const {
  std::lock_guard l(mu_);
  return settings_;
}

void ReferencePoller::reconfigure(const ReferenceSettings& next) {
  std::lock_guard l(mu_);
  settings_ = next;
  changed_ = true;
}

std::vector<im::ReferenceMinute> ReferencePoller::take() {
  std::vector<im::ReferenceMinute> q;
  std::lock_guard l(mu_);
  q.swap(queue_);
  return q;
}

ReferencePoller::Counters ReferencePoller::counters() const {
  std::lock_guard l(mu_);
  return counters_;
}

std::string ReferencePoller::fetch_error() const {
  std::lock_guard l(mu_);
  return fetch_error_;
}

bool ReferencePoller::wait_wall(double seconds) {
  std::unique_lock l(mu_);
  return !cv_.wait_for(l, std::chrono::duration<double>(seconds), [&] { return stopping_.load(); });
}

void ReferencePoller::run() {
  std::string error;
  std::unique_ptr<Store> reader = Store::open(store_path_, error);
  if (!reader) {
    spdlog::error("reference: {}", error);
    return;
  }
  while (!stopping_) {
    ReferenceSettings rs;
    {
      std::lock_guard l(mu_);
      rs = settings_;
      changed_ = false;
    }
    poll_with(rs, *reader);
  }
}

void ReferencePoller::poll_with(const ReferenceSettings& rs, Store& reader) {
  im::ClientConfig cc = rs;
  cc.http.cancel = &stopping_;
  // Back-off delays are the server's time, not the simulation's: wall seconds.
  im::ReferenceClient client(cc, [this](double s) { wait_wall(s); });
  ReferenceSyncConfig sc;
  sc.backfill_days = rs.backfill_days;
  sc.min_refetch_interval_s = rs.poll_s;
  std::map<std::int64_t, TimeNs> handed_over;  // day → its latest minute handed to the comparison
  ReferenceSync sync(
      client, reader, [this](StoreWriter::Work w) { writer_.push(std::move(w)); }, sc);
  while (!stopping_) {
    ReferenceSyncPoll p = sync.poll(clock_.now());
    // A partial day is fetched whole again as it grows: only the minutes not handed over yet go
    // on (a day's minutes come in time order, so the latest one handed over marks the rest).
    std::erase_if(p.minutes, [&](const im::ReferenceMinute& m) {
      TimeNs& latest = handed_over[floor_div(m.time, kNsPerDay)];
      if (latest != 0 && m.time <= latest) return true;
      latest = m.time;
      return false;
    });
    while (handed_over.size() > 400)
      handed_over.erase(handed_over.begin());
    for (const im::ReferenceMinute& m : p.minutes)
      dds_.write(dds::reference_minute(observatory_, m, p.data_types[floor_div(m.time, kNsPerDay)]));
    {
      std::lock_guard l(mu_);
      counters_.minutes += p.minutes.size();
      counters_.requests += static_cast<std::uint64_t>(p.requests);
      counters_.failures += static_cast<std::uint64_t>(p.failures);
      if (p.failures > 0) {
        if (fetch_error_ != p.last_error) spdlog::warn("reference {}: {}", observatory_, p.last_error);
        fetch_error_ = p.last_error;
      } else if (p.requests > 0) {
        fetch_error_.clear();
      }
      queue_.insert(queue_.end(), p.minutes.begin(), p.minutes.end());
    }
    if (!p.minutes.empty())
      spdlog::log(p.minutes.size() >= 60 ? spdlog::level::info : spdlog::level::debug,
                  "reference {}: {} new minute(s) from {} request(s)", observatory_, p.minutes.size(),
                  p.requests);
    if (!wait_wall(clock_.wall_seconds(rs.poll_s))) break;
    std::lock_guard l(mu_);
    if (changed_) break;  // rebuilt with the new settings
  }
}

}  // namespace moura
