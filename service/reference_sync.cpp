#include "service/reference_sync.hpp"

#include <algorithm>
#include <cmath>

namespace moura {

std::string data_type_name(iaga::DataType t) {
  return t == iaga::DataType::unknown ? std::string("variation") : std::string(iaga::to_string(t));
}

ReferenceSync::ReferenceSync(intermagnet::ReferenceClient& client, Store& store, Queue queue,
                             ReferenceSyncConfig config)
    : client_(client), queue_(std::move(queue)), config_(config) {
  for (const FetchDayRow& r : store.fetch_days(client_.config().observatory))
    cursors_[r.day] = r;
}

std::vector<std::int64_t> ReferenceSync::plan(TimeNs now) const {
  const std::int64_t today = floor_div(now, kNsPerDay);
  std::vector<std::int64_t> out;
  for (std::int64_t d = today - config_.backfill_days; d <= today; ++d) {
    const auto it = cursors_.find(d);
    if (it == cursors_.end()) {
      out.push_back(d);  // never fetched (or every attempt failed)
      continue;
    }
    const double since_s = seconds_from_ns(now - it->second.fetched);
    const bool complete = it->second.minutes >= 1440;
    if (!complete && since_s >= config_.min_refetch_interval_s)
      out.push_back(d);
    else if (complete && since_s >= config_.recheck_complete_after_s &&
             data_type_rank(it->second.data_type) < 4)
      out.push_back(d);
  }
  if (static_cast<int>(out.size()) > config_.max_requests_per_poll)
    out.resize(static_cast<std::size_t>(config_.max_requests_per_poll));
  return out;
}

ReferenceSyncPoll ReferenceSync::poll(TimeNs now) {
  ReferenceSyncPoll result;
  const std::string obs = client_.config().observatory;
  for (const std::int64_t day : plan(now)) {
    const intermagnet::FetchResult r = client_.fetch_chunk(day, 1);
    ++result.requests;
    for (const intermagnet::Attempt& a : r.attempts) {
      FetchLogRow row{now, a.url, a.status, a.outcome, a.seconds};
      queue_([row](Store& s) { return s.log_fetch(row); });
    }
    if (!r.ok) {
      ++result.failures;
      result.last_error = r.error ? r.error->reason : "failed";
      continue;  // the day stays in the plan: the next poll tries again
    }
    const std::string type = data_type_name(r.provenance.data_type);
    FetchDayRow cursor{obs,  day, r.complete_minutes_per_day.empty() ? 0 : r.complete_minutes_per_day[0],
                       type, now, ""};
    const auto previous = cursors_.find(day);
    // A fetch that came back worse than what is stored (fewer minutes of the same or a lower state)
    // does not move the cursor back; the stored minutes are kept by the store's rank rule anyway.
    if (previous != cursors_.end() && data_type_rank(previous->second.data_type) >= data_type_rank(type) &&
        previous->second.minutes > cursor.minutes) {
      cursor.minutes = previous->second.minutes;
      cursor.data_type = previous->second.data_type;
    }
    cursors_[day] = cursor;
    std::vector<ReferenceRow> rows;
    rows.reserve(r.minutes.size());
    for (const intermagnet::ReferenceMinute& m : r.minutes)
      rows.push_back({obs, m.time, m.x, m.y, m.z, m.f, type});
    queue_([rows = std::move(rows), cursor](Store& s) {
      for (const ReferenceRow& row : rows)
        if (const int rc = s.put_reference(row); rc != SQLITE_OK) return rc;
      return s.put_fetch_day(cursor);
    });
    result.minutes.insert(result.minutes.end(), r.minutes.begin(), r.minutes.end());
    result.days_fetched.push_back(day);
    result.data_types[day] = type;
  }
  std::sort(result.minutes.begin(), result.minutes.end(),
            [](const auto& a, const auto& b) { return a.time < b.time; });
  return result;
}

}  // namespace moura
