// The report of one UTC day (docs/architecture.md §1, the nightly job; docs/report.md): from the store, a
// self-contained HTML page with plots (uPlot, embedded at build time, no network), report.json with
// every plotted series, and CSV files with the same numbers, written atomically into one folder.
// `moura serve` calls it from its scheduler with a read-only Store; `moura report` on demand.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "service/store.hpp"

namespace moura {

inline constexpr const char* kReportSchema = "moura.report/1";

struct ReportOptions {
  std::string station;
  std::string observatory;
  std::int64_t day = 0;  // days since the epoch
  std::string out_dir;
  int history_days = 30;  // the estimates' plot over this many days, ending with the day
};

struct ReportOutcome {
  bool ok = false;
  bool bad_input = false;  // the day has no data, or an option is out of range (exit 2, not 1)
  std::string error;
  std::string html, json;        // paths written
  std::vector<std::string> csv;  // paths written
  // A few summary numbers (report.json's "summary" has them too).
  std::size_t moura_minutes = 0, reference_minutes = 0;  // of 1440
  double moura_completeness = 0, reference_completeness = 0;
  std::size_t estimates = 0;           // of the day, all axes
  std::size_t storms = 0;              // events overlapping the day, all sources
  std::int64_t suppressed_frames = 0;  // transmission errors of the day, all axes (Table 13)
  std::size_t page_bytes = 0;
};

ReportOutcome write_report(Store& store, const ReportOptions& options);

}  // namespace moura
