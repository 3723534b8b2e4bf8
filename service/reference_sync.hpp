// Keeps the store's copy of the reference observatory's minutes complete (issue: the live service):
// at each poll it decides, from the fetch cursors, which days need fetching — a day never fetched
// (an outage's gap is backfilled), a partial day (completed later), today, and complete days that
// may have a better publication state by now — fetches them with the INTERMAGNET client, and hands
// the store writes to the writer thread. The cursors are read once from the store at start, so a
// restart resumes where the last run stopped.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "intermagnet/reference_client.hpp"
#include "service/store.hpp"

namespace moura {

// The store's name of a publication state (reference_minutes.data_type): an unknown one is "variation".
std::string data_type_name(iaga::DataType t);

struct ReferenceSyncConfig {
  int backfill_days = 30;               // how far back gaps are filled
  double min_refetch_interval_s = 600;  // a partial day (or today) is asked again at most this often
  double recheck_complete_after_s = 7 * 86400.0;  // complete days are re-fetched after this (better state)
  int max_requests_per_poll = 31;                 // bounds one poll after a long outage
};

struct ReferenceSyncPoll {
  std::vector<intermagnet::ReferenceMinute> minutes;  // newly received, in time order
  std::vector<std::int64_t> days_fetched;
  std::map<std::int64_t, std::string> data_types;  // per fetched day: variation, provisional, ...
  int requests = 0, failures = 0;
  std::string last_error;
};

class ReferenceSync {
 public:
  using Queue = std::function<void(StoreWriter::Work)>;
  // `store` is read once here (the cursors); writes go through `queue` (the store's writer).
  ReferenceSync(intermagnet::ReferenceClient& client, Store& store, Queue queue,
                ReferenceSyncConfig config = {});

  ReferenceSyncPoll poll(TimeNs now);
  // The days the next poll at `now` would fetch, oldest first.
  std::vector<std::int64_t> plan(TimeNs now) const;
  const std::map<std::int64_t, FetchDayRow>& cursors() const { return cursors_; }

 private:
  intermagnet::ReferenceClient& client_;
  Queue queue_;
  ReferenceSyncConfig config_;
  std::map<std::int64_t, FetchDayRow> cursors_;
};

}  // namespace moura
