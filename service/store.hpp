// The SQLite store (WAL, prepared statements only, a versioned schema with migrations). It keeps
// what the service must not lose: minutes, reference minutes, comparisons, estimates, storm events,
// fetch cursors and the fetch log, suppression counters, and the estimators' and detectors' state,
// so that a restart resumes where it stopped. Frame-rate samples are optional.
//
// A Store is used by one thread (the writer; StoreWriter runs it). Readers open their own Store.
#pragma once

#include <sqlite3.h>

#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/time.hpp"

namespace moura {

inline constexpr int kSchemaVersion = 1;

struct MinuteRow {
  std::string station;
  TimeNs time = 0;
  std::array<double, 3> b1{}, b2{};
  double tmp1 = 0, tmp2 = 0;
  double coverage = 0;
};

struct ReferenceRow {
  std::string observatory;
  TimeNs time = 0;
  double x = 0, y = 0, z = 0, f = 0;
  std::string data_type;  // variation < provisional < quasi-definitive < definitive
};

struct ComparisonRow {
  std::string station;
  TimeNs time = 0;
  std::array<double, 3> reference{}, sensor1{}, sensor2{};
  std::array<double, 6> residual{};
  double temperature1 = 0, temperature2 = 0;
};

struct EstimateRow {
  std::string station, axis;
  TimeNs time = 0;
  double eq22_ppm_per_c = 0, per_c = 0, stderr_per_c = 0, bias_nt = 0, temperature_span_c = 0;
  std::int64_t n = 0;
  std::string status;
};

struct StormRow {
  std::string station, source;
  TimeNs onset = 0, minimum_time = 0, end = 0;  // end 0 while it goes on
  double delta_h_nt = 0;
  std::string storm_class;
  TimeNs sudden_commencement = 0;
  double sudden_commencement_nt = 0;
};

// A frame-rate sample (kept only when [store] frame_samples is on).
struct SampleRow {
  std::string station;
  TimeNs time = 0;
  std::uint32_t seq = 0;
  std::array<double, 3> b1{}, b2{};
  std::uint32_t flags = 0;
};

// Where fetching stands for one observatory and day.
struct FetchDayRow {
  std::string observatory;
  std::int64_t day = 0;   // days since the epoch
  int minutes = 0;        // complete minutes stored
  std::string data_type;  // the best publication state stored
  TimeNs fetched = 0;     // when last fetched
  std::string modified;   // the service's modification stamp, when it gives one
};

struct FetchLogRow {
  TimeNs time = 0;
  std::string url;
  long status = 0;
  std::string outcome;
  double seconds = 0;
};

// Rank of a publication state: a stored minute is replaced only by one of equal or better rank.
int data_type_rank(const std::string& data_type);

class Store {
 public:
  // Opens (creating when absent) and migrates to kSchemaVersion. A file of a newer schema is refused.
  static std::unique_ptr<Store> open(const std::string& path, std::string& error, bool read_only = false);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  int schema_version();
  const std::string& path() const { return path_; }

  // Writes. Each returns the SQLite result code (SQLITE_OK or SQLITE_DONE on success).
  int begin();
  int commit();
  int rollback();
  int put_minute(const MinuteRow& r);
  // Inserted, or replacing a stored minute of lower or equal rank; a better stored minute is kept.
  int put_reference(const ReferenceRow& r);
  int put_comparison(const ComparisonRow& r);
  int put_estimate(const EstimateRow& r);
  int put_storm(const StormRow& r);  // keyed by station, source, onset: updated as the storm develops
  int put_fetch_day(const FetchDayRow& r);
  int log_fetch(const FetchLogRow& r);
  int add_suppressions(const std::string& station, std::int64_t day, const std::string& axis,
                       const std::string& reason, std::int64_t count);
  // Values are kept byte for byte (binary allowed).
  int put_state(const std::string& name, const std::string& value);
  int put_sample(const SampleRow& r);
  // Deletes minutes, comparisons and the fetch log older than `before` (retention); returns rows deleted.
  std::int64_t prune(TimeNs before);

  // Reads.
  std::vector<MinuteRow> minutes(const std::string& station, TimeNs from, TimeNs to);
  std::optional<TimeNs> last_minute(const std::string& station);
  std::vector<ReferenceRow> reference_minutes(const std::string& observatory, TimeNs from, TimeNs to);
  std::vector<ComparisonRow> comparisons(const std::string& station, TimeNs from, TimeNs to);
  std::vector<EstimateRow> estimates(const std::string& station, TimeNs from, TimeNs to);
  std::vector<StormRow> storms(const std::string& station, TimeNs from, TimeNs to);
  std::vector<FetchDayRow> fetch_days(const std::string& observatory);
  std::vector<FetchLogRow> fetch_log(TimeNs from, TimeNs to);
  std::optional<std::string> state(const std::string& name);
  std::int64_t sample_count(const std::string& station);
  // Suppressed frames per axis and reason over [first_day, last_day].
  std::vector<std::tuple<std::string, std::string, std::int64_t>> suppressions(const std::string& station,
                                                                               std::int64_t first_day,
                                                                               std::int64_t last_day);

  std::string last_error() const;

 private:
  Store() = default;
  sqlite3_stmt* prepare(const char* sql);
  bool migrate(std::string& error);
  sqlite3* db_ = nullptr;
  std::string path_;
  std::vector<std::pair<const char*, sqlite3_stmt*>> statements_;
};

// The store's one writer thread. Work is queued as functions of the Store and run in batched
// transactions; when a batch fails (disk full, the database locked by another process), it is kept
// and tried again, the state says why, and nothing queued is lost (up to `max_queue` items, after
// which the oldest are dropped and counted).
class StoreWriter {
 public:
  using Work = std::function<int(Store&)>;
  StoreWriter(std::unique_ptr<Store> store, std::size_t max_queue = 1'000'000, double retry_s = 1.0);
  ~StoreWriter();  // flushes what it can, then stops

  void push(Work w);
  // Blocks until everything queued so far is committed, or `seconds` passes; true when flushed.
  bool flush(double seconds);
  std::string state() const;  // "ok", "disk full", "locked", or the error
  std::size_t backlog() const;
  std::uint64_t dropped() const;

 private:
  void run();
  std::unique_ptr<Store> store_;
  std::size_t max_queue_;
  double retry_s_;
  mutable std::mutex mu_;
  std::condition_variable cv_, done_cv_;
  std::deque<Work> queue_;
  std::size_t in_flight_ = 0;
  std::uint64_t dropped_ = 0;
  std::string state_ = "ok";
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace moura
