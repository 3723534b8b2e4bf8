// The SQLite store (WAL, prepared statements only, a versioned schema with migrations). It keeps
// what the service must not lose: minutes, reference minutes, comparisons, estimates, storm events,
// fetch cursors and the fetch log, suppression counters, and the estimators' and detectors' state,
// so that a restart resumes where it stopped. Frame-rate samples are optional.
//
// A Store is used by one thread (the writer; StoreWriter runs it). Readers open their own Store.
#pragma once

#include <sqlite3.h>

#include <array>
#include <atomic>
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
#include "service/store_rows.hpp"

namespace moura {

// 2: the estimates' σs, rotation_estimates and the observed storm ΔH (issue 16); 3: the K index (issue 14)
inline constexpr int kSchemaVersion = 3;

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
  int put_rotation(const RotationRow& r);  // keyed by station, sensor, time
  int put_storm(const StormRow& r);        // keyed by station, source, onset: updated as the storm develops
  // Keyed by station, source, start: a final replaces the provisional row of its interval; a provisional
  // replaces a provisional only (a final is never made provisional again).
  int put_kindex(const KIndexRow& r);
  int put_fetch_day(const FetchDayRow& r);
  int log_fetch(const FetchLogRow& r);
  int add_suppressions(const std::string& station, std::int64_t day, const std::string& axis,
                       const std::string& reason, std::int64_t count);
  // Values are kept byte for byte (binary allowed).
  int put_state(const std::string& name, const std::string& value);
  int put_sample(const SampleRow& r);
  // Deletes minutes, comparisons, samples and the fetch log older than `before` (retention); returns
  // rows deleted, or -1 when a deletion failed (last_error() says why).
  std::int64_t prune(TimeNs before);
  // The same, with the SQLite result code; `deleted` counts the rows.
  int prune(TimeNs before, std::int64_t& deleted);
  // True between begin() and commit()/rollback(), unless SQLite rolled the transaction back itself.
  bool in_transaction() const;
  // The extended result code of the connection's last failed call.
  int error_code() const;

  // Reads.
  std::vector<MinuteRow> minutes(const std::string& station, TimeNs from, TimeNs to);
  std::optional<TimeNs> last_minute(const std::string& station);
  std::vector<ReferenceRow> reference_minutes(const std::string& observatory, TimeNs from, TimeNs to);
  std::vector<ComparisonRow> comparisons(const std::string& station, TimeNs from, TimeNs to);
  std::vector<EstimateRow> estimates(const std::string& station, TimeNs from, TimeNs to);
  std::vector<RotationRow> rotations(const std::string& station, TimeNs from, TimeNs to);
  std::vector<StormRow> storms(const std::string& station, TimeNs from, TimeNs to);
  // The K of every source with its interval's start in [from, to), by source then start.
  std::vector<KIndexRow> kindex(const std::string& station, TimeNs from, TimeNs to);
  std::vector<FetchDayRow> fetch_days(const std::string& observatory);
  std::vector<FetchLogRow> fetch_log(TimeNs from, TimeNs to);
  std::optional<std::string> state(const std::string& name);
  std::int64_t sample_count(const std::string& station);
  // The frame-rate samples in [from, to), in time order, handed to `row` one at a time (a day at 100 Hz is
  // millions: never held whole); `row` returns false to stop. Returns the rows handed over.
  std::int64_t for_each_sample(const std::string& station, TimeNs from, TimeNs to,
                               const std::function<bool(const SampleRow&)>& row);
  // Rows in [from, to) (for a reader's bounds: the HAPI server's row cap).
  std::int64_t count_minutes(const std::string& station, TimeNs from, TimeNs to);
  std::int64_t count_comparisons(const std::string& station, TimeNs from, TimeNs to);
  // The first and last minute stored of the station (nullopt when none).
  std::optional<std::pair<TimeNs, TimeNs>> minute_span(const std::string& station);
  // Suppressed frames per axis and reason over [first_day, last_day].
  std::vector<std::tuple<std::string, std::string, std::int64_t>> suppressions(const std::string& station,
                                                                               std::int64_t first_day,
                                                                               std::int64_t last_day);
  // The stations and observatories the store holds; nullopt, with `error`, when they cannot be read.
  std::optional<StoreSubjects> subjects(std::string& error);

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
// and tried again, the state says why, and nothing queued is lost up to `max_queue` items. Beyond,
// the oldest are dropped and counted (an error in the log, and Health says so), and from then on no
// checkpoint is committed (push_checkpoint): the last one stored stays before the rows dropped, so
// that a restart makes them again from the raw journal.
//
// At most one checkpoint waits: a newer one replaces the one not yet committed (its state is worth
// nothing once a newer exists; the rows it adds to are carried into the newer), so a store that cannot
// be written for a day holds one checkpoint's state in memory, not one per `checkpoint_s` (a 14-day
// comparison state is ≈ 4.4 MB). A checkpoint is committed in the batch of the last work queued before
// it, or in a later one, never before that work.
class StoreWriter {
 public:
  using Work = std::function<int(Store&)>;
  // A checkpoint's work in two parts: `increments`, rows that add to what is stored (`count = count +
  // …`), committed only with the checkpoint they belong to so that a restart from the one before never
  // counts them twice (may be empty); `state`, the state and its position, which a newer checkpoint
  // replaces.
  struct CheckpointWork {
    Work increments;
    Work state;
  };
  StoreWriter(std::unique_ptr<Store> store, std::size_t max_queue = 1'000'000, double retry_s = 1.0);
  ~StoreWriter();  // flushes what it can, then stops

  void push(Work w);
  // Run in the writer's thread before each commit (the service syncs the raw journal there, so that
  // nothing is committed that a power cut could take from the journal). Set before the first push.
  void before_commit(std::function<void()> f) { before_commit_ = std::move(f); }
  // Run in the writer's thread after each commit that succeeded (the service learns there which
  // checkpoint is stored). Set before the first push.
  void after_commit(std::function<void()> f) { after_commit_ = std::move(f); }
  // A checkpoint's work (service/checkpoint.hpp): committed after everything pushed before it, but not
  // once anything was dropped (counted in held_checkpoints()); a newer one pushed while it waits takes
  // its place (counted in replaced_checkpoints()).
  void push_checkpoint(CheckpointWork w);
  void push_checkpoint(Work state) { push_checkpoint(CheckpointWork{nullptr, std::move(state)}); }
  std::uint64_t held_checkpoints() const;
  std::uint64_t replaced_checkpoints() const;
  // Blocks until everything queued so far is committed, or `seconds` passes; true when flushed.
  bool flush(double seconds);
  std::string state() const;    // "ok", "disk full", "locked", or the error
  std::size_t backlog() const;  // works queued or in a batch, the waiting checkpoint included
  std::uint64_t dropped() const;
  // Works refused for good (an error that retrying cannot mend: the statement does not compile
  // against the file's schema, a constraint), each dropped alone and logged; and the last one's error.
  std::uint64_t refused() const;
  std::string last_refused() const;

 private:
  void run();
  bool trim_locked();
  void log_first_drop() const;
  std::unique_ptr<Store> store_;
  std::size_t max_queue_;
  double retry_s_;
  mutable std::mutex mu_;
  std::condition_variable cv_, done_cv_;
  // The checkpoint waiting (at most one): `ahead` counts the works queued or in flight that must be
  // committed before it, or with it.
  struct PendingCheckpoint {
    CheckpointWork work;
    std::size_t ahead = 0;
  };
  static CheckpointWork merge(CheckpointWork older, CheckpointWork newer);
  bool checkpoint_ready_locked(std::size_t taken) const;
  std::deque<Work> queue_;
  std::optional<PendingCheckpoint> pending_;
  std::size_t in_flight_ = 0, in_flight_rows_ = 0;
  std::uint64_t replaced_ = 0;
  std::uint64_t dropped_ = 0;
  std::uint64_t refused_ = 0;
  std::atomic<bool> dropped_any_{false};
  std::atomic<std::uint64_t> held_{0};
  std::string last_refused_;
  std::string state_ = "ok";
  bool stop_ = false;
  std::function<void()> before_commit_, after_commit_;
  std::thread thread_;
};

// The work that stores a row (keyed: storing one again rewrites it), for StoreWriter::push.
StoreWriter::Work store_work(SampleRow r);
StoreWriter::Work store_work(MinuteRow r);
StoreWriter::Work store_work(ComparisonRow r);
StoreWriter::Work store_work(EstimateRow r);
StoreWriter::Work store_work(RotationRow r);
StoreWriter::Work store_work(StormRow r);
StoreWriter::Work store_work(KIndexRow r);
// Retention: deletes what is older than `before` (Store::prune).
StoreWriter::Work prune_work(TimeNs before);

}  // namespace moura
