#include "service/report_scheduler.hpp"

#include <charconv>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "service/export.hpp"
#include "service/report.hpp"

namespace moura {

namespace fs = std::filesystem;

namespace {
constexpr const char* kReportState = "report.last_day";
}

std::int64_t ReportScheduler::next_day(Store& store) {
  const std::optional<std::string> d = store.state(kReportState);
  if (!d) return INT64_MIN;
  std::int64_t day = 0;
  const auto [end, ec] = std::from_chars(d->data(), d->data() + d->size(), day);
  if (ec != std::errc() || end != d->data() + d->size() || day == INT64_MAX) {
    // A damaged row (std::stoll threw here, outside any handler): refused, as if no report were made.
    spdlog::error("report: the store's {} is damaged ('{}'); refused, reports start afresh", kReportState,
                  *d);
    return INT64_MIN;
  }
  return day + 1;
}

ReportScheduler::ReportScheduler(std::string store_path, std::string station, std::string observatory,
                                 std::int64_t next_day, const ServiceClock& clock, StoreWriter& writer,
                                 dds::Publisher& dds)
    : store_path_(std::move(store_path)),
      station_(std::move(station)),
      observatory_(std::move(observatory)),
      clock_(clock),
      writer_(writer),
      dds_(dds),
      next_day_(next_day) {}

ReportScheduler::~ReportScheduler() {
  join();
}

void ReportScheduler::join() {
  if (thread_.joinable()) thread_.join();
}

namespace {

// The latest day whose report is due at `t` under `rs`.
std::int64_t latest_due(TimeNs t, const ReportSettings& rs) {
  const std::int64_t day = floor_div(t, kNsPerDay);
  const TimeNs at = TimeNs{rs.time_utc_min} * 60 * kNsPerSecond;
  return t - day * kNsPerDay >= at ? day - 1 : day - 2;
}

}  // namespace

bool ReportScheduler::due(const ReportSettings& rs) const {
  if (!rs.enabled || running_) return false;
  const TimeNs t = clock_.now();
  const std::int64_t next = next_day_ == INT64_MIN ? floor_div(t, kNsPerDay) : next_day_;
  return next <= latest_due(t, rs);
}

void ReportScheduler::schedule(const ReportSettings& rs, const ExportSettings& es, bool seconds) {
  if (!rs.enabled || running_) return;
  const TimeNs t = clock_.now();
  const std::int64_t day = floor_div(t, kNsPerDay);
  // A station's first start: its first report is of the day it started (not of days before it ran).
  // Kept in the store at once, so that a restart before that report still makes it.
  if (next_day_ == INT64_MIN) {
    next_day_ = day;
    writer_.push([d = day - 1](Store& s) { return s.put_state(kReportState, std::to_string(d)); });
  }
  if (next_day_ > latest_due(t, rs)) return;
  const std::int64_t d = next_day_++;
  join();
  running_ = true;
  thread_ = std::thread([this, d, rs, es, seconds] { write(d, rs, es, seconds); });
}

void ReportScheduler::write(std::int64_t d, const ReportSettings& rs, const ExportSettings& es,
                            bool seconds) {
  writer_.flush(30);  // the day's rows, committed
  const std::string date = format_iso8601(d * kNsPerDay).substr(0, 10);
  std::string error;
  std::unique_ptr<Store> reader = Store::open(store_path_, error, true);
  ReportOutcome r;
  if (reader) {
    ReportOptions ro;
    ro.station = station_;
    ro.observatory = observatory_;
    ro.day = d;
    ro.out_dir = (fs::path(rs.dir) / date).string();
    ro.history_days = rs.history_days;
    r = write_report(*reader, ro);
  } else {
    r.error = error;
  }
  if (r.ok) {
    spdlog::info("report {}: {} ({} of 1440 minutes, {} reference minutes, {} storm(s))", date, r.html,
                 r.moura_minutes, r.reference_minutes, r.storms);
    const std::string path = fs::absolute(r.html).string();
    dds_.write(dds::report_announcement(station_, date, path));
    ++reports_;
  } else {
    spdlog::log(r.bad_input ? spdlog::level::warn : spdlog::level::err, "report {}: {}", date, r.error);
  }
  if (es.enabled) write_export_files(d, date, rs, es, seconds);
  writer_.push([d](Store& s) { return s.put_state(kReportState, std::to_string(d)); });
  running_ = false;
}

void ReportScheduler::write_export_files(std::int64_t d, const std::string& date, const ReportSettings& rs,
                                         const ExportSettings& es, bool seconds) {
  std::string error;
  std::unique_ptr<Store> reader = Store::open(store_path_, error, true);
  if (!reader) {
    spdlog::error("export {}: {}", date, error);
    return;
  }
  ExportOptions o;
  o.station = station_;
  o.observatory = observatory_;
  o.day = d;
  o.settings = es;
  o.out_dir = es.dir.empty() ? (fs::path(rs.dir) / date).string() : es.dir;
  for (ExportInterval interval : {ExportInterval::minute, ExportInterval::second}) {
    if (interval == ExportInterval::second && !seconds) continue;
    o.interval = interval;
    const ExportOutcome x = write_export(*reader, o);
    if (x.ok) {
      spdlog::info("export {}: {} ({} of {} records with X Y Z)", date, x.path, x.present, x.records);
      ++exports_;
    } else {
      spdlog::log(x.bad_input ? spdlog::level::warn : spdlog::level::err, "export {}: {}", date, x.error);
    }
  }
}

}  // namespace moura
