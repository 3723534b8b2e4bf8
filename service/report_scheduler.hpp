// The nightly report (docs/report.md): when [report] time_utc of the service's clock has passed, the
// report of the day that ended is written on a thread of its own (from a read-only connection to the
// store) and announced on ReportAnnouncement. The last day reported is kept in the store, so a restart
// neither repeats a report nor misses one. The day's IAGA-2002 file is written beside it (docs/export.md).
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <thread>

#include "service/clock.hpp"
#include "service/dds/samples.hpp"
#include "service/station_config.hpp"
#include "service/store.hpp"

namespace moura {

class ReportScheduler {
 public:
  // The day the next report is of, from the store's state (INT64_MIN when none was made: then the
  // first report is of the day the station started).
  static std::int64_t next_day(Store& store);

  // `writer`, `dds` and `clock` outlive it.
  ReportScheduler(std::string store_path, std::string station, std::string observatory, std::int64_t next_day,
                  const ServiceClock& clock, StoreWriter& writer, dds::Publisher& dds);
  ~ReportScheduler();  // joins
  ReportScheduler(const ReportScheduler&) = delete;
  ReportScheduler& operator=(const ReportScheduler&) = delete;

  // Starts the report that is due under `rs`, unless one is running, and with it the day's IAGA-2002
  // file(s) under `es` (docs/export.md): the minute file, and the second file when `seconds` (the store
  // keeps frame samples). Called by one thread.
  void schedule(const ReportSettings& rs, const ExportSettings& es = disabled_export(), bool seconds = false);
  // Whether schedule() would start a report now (`moura reprocess` flushes the store first and waits
  // for it, so that the report is made of the rows up to the data's time, whatever the machine's speed).
  bool due(const ReportSettings& rs) const;
  static ExportSettings disabled_export() {
    ExportSettings e;
    e.enabled = false;
    return e;
  }
  std::uint64_t exports() const { return exports_; }
  // Waits for a report in progress.
  void join();
  std::uint64_t reports() const { return reports_; }

 private:
  void write(std::int64_t day, const ReportSettings& rs, const ExportSettings& es, bool seconds);
  void write_export_files(std::int64_t day, const std::string& date, const ReportSettings& rs,
                          const ExportSettings& es, bool seconds);

  const std::string store_path_, station_, observatory_;
  const ServiceClock& clock_;
  StoreWriter& writer_;
  dds::Publisher& dds_;
  std::int64_t next_day_;
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> reports_{0};
  std::atomic<std::uint64_t> exports_{0};
  std::thread thread_;
};

}  // namespace moura
