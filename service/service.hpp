// The live service (docs/architecture.md §1; `moura serve`, `moura demo`): instrument input → the comparison
// (fusion/comparison.hpp, the very object `moura compare` runs) → DDS and the SQLite store; the
// reference observatory fetched on its own thread; Health; the nightly report.
//
// Threads: the fusion thread owns the input, the raw journal and the Comparison, and publishes and
// queues store writes as outputs appear (so a frame reaches DDS without a hand-over); the reference
// thread polls INTERMAGNET and hands new minutes to the fusion thread; the store's writer thread
// commits; a report thread runs when a report is due. The caller's thread handles signals.
//
// Restart: every [store] checkpoint_s of data time, the fusion thread stores a checkpoint — the
// comparison's whole state, the raw journal's position, the suppression counters — in the same
// queue as the rows it produced, so the store always holds a checkpoint and the rows up to it.
// At start the checkpoint is restored and the journal's lines after it are replayed: after kill -9
// nothing is lost and nothing is counted twice (rows are keyed; suppression counts go with the
// checkpoints). The checkpoint's codec and restore: service/checkpoint.hpp.
//
// This is the orchestration; the outputs' mappings are service/rows.hpp (store) and
// service/dds/samples.hpp (DDS), the reference thread service/reference_poller.hpp, the report's
// scheduling service/report_scheduler.hpp.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "service/clock.hpp"
#include "service/config.hpp"

namespace moura {

// `moura reprocess` (docs/reprocess.md): the station's raw journal run through this service's own
// pipeline again, as the restart's replay runs it, on the caller's thread (Service::reprocess()), from where
// the store's checkpoint stands (or the journal's start) through `last_day`'s file. What differs from
// `moura serve`: no input, DDS, reference thread nor HAPI server; the journal is only read; the reference's
// minutes come from IAGA-2002 day files, each handed to the comparison (and the store) just before the
// first frame at or after its time, as if it arrived on time; the service's clock is the data's time (the
// newest frame's), which also drives the checkpoints' `made`, the retention and the nightly reports, each
// made as its time passes, after the store has committed everything before it.
struct ReprocessSettings {
  std::string journal_dir;    // the station's raw journal, read only
  std::string reference_dir;  // the observatory's IAGA-2002 day files (service/reference_files.hpp)
  std::optional<std::int64_t> last_day;  // the last journal day file processed (days since the epoch)
  // `--month`: the run must start within this month (the store stands at its start, or within it).
  std::optional<std::int64_t> month_first_day;
};

struct ServiceOptions {
  Config config;
  // The instrument the simulator's frames come from (default: the calibration itself). The demo
  // gives one with other ΔOFFSET coefficients, for the estimators to find.
  std::optional<InstrumentConfig> simulator_truth;
  std::optional<ReprocessSettings> reprocess;
};

// What Service::reprocess() did.
struct ReprocessSummary {
  bool nothing_to_do = false;  // the store already stands past the run's last file: nothing was written
  std::string message;         // why nothing was done, or "" ; the error that stopped the run (failed)
  bool failed = false;         // a bad reference file or a store that cannot be written: stopped there
  bool bad_input = false;      // failed on a bad input file (exit 2), not on the store (exit 1)
  bool resumed = false;        // from the store's checkpoint
  std::string from, to;        // journal positions, "file:offset"
  std::uint64_t lines = 0, frames = 0, bad_lines = 0, reference_minutes = 0, reference_files = 0;
  std::uint64_t missing_reference_days = 0, reports = 0, checkpoints = 0, minutes = 0, estimates = 0;
};

struct ServiceCounters {
  std::uint64_t lines = 0, frames = 0, bad_lines = 0, replayed_lines = 0;
  std::uint64_t samples_published = 0, minutes = 0, comparisons = 0, estimates = 0, storm_updates = 0;
  std::uint64_t reference_minutes = 0, fetch_requests = 0, fetch_failures = 0;
  std::uint64_t checkpoints = 0, reports = 0;
  bool restored = false;  // started from a checkpoint
};

class Service {
 public:
  // Opens the store, the journal, DDS and the input; restores the checkpoint. nullptr with `error`
  // (one line naming what failed) when the service cannot run.
  // `bad_input` (when given) tells a refusal of the input (exit 2) from a failure (exit 1).
  static std::unique_ptr<Service> create(ServiceOptions options, std::string& error,
                                         bool* bad_input = nullptr);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  void start();
  // ServiceOptions::reprocess: runs the journal through, on this thread, then stops (stop()).
  ReprocessSummary reprocess();
  // True when the input has ended (a plain file) and everything was processed.
  bool finished() const;
  // True once the raw journal's lines after the checkpoint have been processed again and the input is
  // read live: what systemd's READY=1 says.
  bool ready() const;
  // Stops the threads, stores a last checkpoint and flushes the store (at most `flush_s` waiting for
  // a store that cannot be written). Idempotent.
  void stop(double flush_s = 30);

  // Applies what can change without a restart; returns one line per change, and what would need a
  // restart (kept as it was).
  std::vector<std::string> reload(const Config& next);

  // The fusion thread went round its loop within `within` (the watchdog's keep-alive condition).
  bool alive(std::chrono::milliseconds within) const;
  ServiceCounters counters() const;
  const ServiceClock& clock() const;
  // systemd's STATUS (every 10 s): the counters and the heap (service/heap.hpp).
  std::string status_line() const;

 private:
  Service();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The part of the configuration the comparison's state depends on: a checkpoint made under another
// one is not restored.
std::string state_fingerprint(const Config& config);

}  // namespace moura
