// `moura reprocess`: a station's raw journal and its reference's IAGA-2002 day files through the live
// service's pipeline again, into a store (service/service.hpp, ReprocessSettings; docs/reprocess.md), month
// by month through its checkpoints. `moura store dump|compare`: what "equal" means for two stores.
#include <cstdio>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "service/atomic_file.hpp"
#include "service/cli/command.hpp"
#include "service/cli/daemon/serve.hpp"
#include "service/config.hpp"
#include "service/service.hpp"
#include "service/store_dump.hpp"

namespace moura::cli {

namespace {

struct ReprocessOptions {
  std::string config, journal, reference, db, month, through, report_dir, log_level = "info";
  bool no_reports = false;
};

// YYYY-MM → its first and last day (days since the epoch).
bool month_days(const std::string& text, const char* option, std::int64_t& first, std::int64_t& last) {
  const auto t = text.size() == 7 ? parse_iso8601(text + "-01T00:00:00Z") : std::nullopt;
  if (!t) {
    fmt::print(stderr, "{}: '{}' is not a month YYYY-MM\n", option, text);
    return false;
  }
  first = floor_div(*t, kNsPerDay);
  const CivilDate d = civil_from_days(first);
  const int y = d.month == 12 ? d.year + 1 : d.year, m = d.month == 12 ? 1 : d.month + 1;
  const auto next = parse_iso8601(fmt::format("{:04d}-{:02d}-01T00:00:00Z", y, m));
  last = floor_div(*next, kNsPerDay) - 1;
  return true;
}

int run_reprocess(const ReprocessOptions& o) {
  setup_logging(o.log_level);
  Config config;
  if (const ConfigResult c = load_config(o.config, config); !c) {
    fmt::print(stderr, "{}\n", c.error->to_string());
    return kBadInput;
  }
  ReprocessSettings rs;
  rs.journal_dir = o.journal;
  rs.reference_dir = o.reference;
  std::int64_t first = 0, last = 0;
  if (!o.month.empty()) {
    if (!month_days(o.month, "--month", first, last)) return kBadInput;
    rs.month_first_day = first;
    rs.last_day = last;
  } else if (!o.through.empty()) {
    if (!month_days(o.through, "--through", first, last)) return kBadInput;
    rs.last_day = last;
  }
  config.station.store.path = o.db;
  config.station.hapi.enabled = false;
  if (!o.report_dir.empty()) config.station.report.dir = o.report_dir;
  if (o.no_reports) config.station.report.enabled = false;
  ServiceOptions so;
  so.config = config;
  so.reprocess = rs;
  std::string error;
  bool bad_input = false;
  std::unique_ptr<Service> service = Service::create(so, error, &bad_input);
  if (!service) {
    spdlog::error("reprocess: {}", error);
    return bad_input ? kBadInput : kFailure;
  }
  const ReprocessSummary s = service->reprocess();
  service.reset();
  if (s.nothing_to_do) {
    spdlog::info("reprocess: {}", s.message);
    fmt::print("{}\n", s.message);
    return kOk;
  }
  const std::string line = fmt::format(
      "reprocessed {} from {} to {}: {} line(s), {} frame(s), {} bad; {} reference minute(s) from {} day "
      "file(s), "
      "{} day(s) without one; {} minute(s), {} estimate(s), {} checkpoint(s), {} report(s)",
      config.station.name, s.from, s.to, s.lines, s.frames, s.bad_lines, s.reference_minutes,
      s.reference_files, s.missing_reference_days, s.minutes, s.estimates, s.checkpoints, s.reports);
  if (s.failed) {
    spdlog::error(
        "reprocess: {}; stopped, the store keeps its last checkpoint (a run after the fix takes it up "
        "from there)",
        s.message);
    fmt::print("{}\n", line);
    return s.bad_input ? kBadInput : kFailure;
  }
  spdlog::info("{}", line);
  fmt::print("{}\n", line);
  return kOk;
}

int run_dump(const std::string& db, const std::string& out) {
  std::string text, error;
  const char* table = nullptr;
  if (!for_each_store_row(
          db,
          [&](const StoreTable& t, const std::vector<std::string>& columns,
              const std::vector<StoreValue>& values) {
            if (table != t.name) {
              table = t.name;
              text += fmt::format("table {} ({})\n", t.name, fmt::join(columns, ", "));
            }
            for (std::size_t c = 0; c < values.size(); ++c)
              text += (c ? "\t" : "") + values[c].text();
            text += '\n';
            return true;
          },
          error)) {
    fmt::print(stderr, "{}\n", error);
    return kBadInput;
  }
  if (out.empty() || out == "-") {
    std::fwrite(text.data(), 1, text.size(), stdout);
    return kOk;
  }
  if (auto e = write_file_atomically(out, text)) {
    fmt::print(stderr, "{}\n", *e);
    return kFailure;
  }
  return kOk;
}

int run_compare(const std::string& a, const std::string& b, const std::vector<std::string>& reports) {
  StoreComparison c;
  std::string error;
  if (!compare_stores(a, b, c, error)) {
    fmt::print(stderr, "{}\n", error);
    return kBadInput;
  }
  if (!c.difference.empty()) {
    fmt::print("differ: {}\n", c.difference);
    return kFailure;
  }
  std::uint64_t files = 0;
  if (reports.size() == 2) {
    const std::string d = compare_trees(reports[0], reports[1], files);
    if (!d.empty()) {
      fmt::print("differ: reports: {}\n", d);
      return kFailure;
    }
  }
  fmt::print("equal: {} tables, {} rows{}\n", c.tables, c.rows,
             reports.size() == 2 ? fmt::format(", {} report files", files) : std::string());
  return kOk;
}

}  // namespace

void add_reprocess_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<ReprocessOptions>();
  CLI::App* cmd = app.add_subcommand(
      "reprocess",
      "a station's raw journal and its reference's IAGA-2002 day files through the live service's pipeline "
      "again, into a store (minutes, comparisons, estimates, storms, K, checkpoints, reports), month by "
      "month "
      "through its checkpoints; no DDS, no network, the data's time (docs/reprocess.md)");
  cmd->add_option("--config", o->config, "the station's configuration (TOML; the calibration to apply)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--journal", o->journal,
                  "the station's raw journal folder (<station>-YYYY-MM-DD.csv), read only")
      ->required();
  cmd->add_option("--reference", o->reference,
                  "the reference observatory's IAGA-2002 one-minute day files (<code>YYYYMMDD<t>min.min)")
      ->required();
  cmd->add_option("--db", o->db, "the store made, or taken up again from its checkpoint")->required();
  auto* month =
      cmd->add_option("--month", o->month,
                      "process this month's journal files (YYYY-MM), in order: the store must stand at "
                      "its start or within it; a month done already is a no-op");
  cmd->add_option("--through", o->through, "process from where the store stands through this month (YYYY-MM)")
      ->excludes(month);
  auto* dir =
      cmd->add_option("--report-dir", o->report_dir, "the nightly reports' folder (replaces [report] dir)");
  cmd->add_flag("--no-reports", o->no_reports, "make no nightly report")->excludes(dir);
  cmd->add_option("--log-level", o->log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  cmd->callback([o, &exit_code] { exit_code = run_reprocess(*o); });
}

void add_store_commands(CLI::App& app, int& exit_code) {
  CLI::App* store =
      app.add_subcommand("store", "a store's content: dump it, compare two (docs/reprocess.md)");
  store->require_subcommand(1);
  auto dump = std::make_shared<std::pair<std::string, std::string>>();
  CLI::App* d = store->add_subcommand(
      "dump", "every table in primary-key order, one row a line (long values as size and CRC-32)");
  d->add_option("db", dump->first, "the store")->required();
  d->add_option("--out", dump->second, "output file ('-' or none: standard output)");
  d->callback([dump, &exit_code] { exit_code = run_dump(dump->first, dump->second); });
  struct CompareOptions {
    std::string a, b;
    std::vector<std::string> reports;
  };
  auto cmp = std::make_shared<CompareOptions>();
  CLI::App* c = store->add_subcommand(
      "compare",
      "whether two stores are equal, every table row by row and value by value to the bit (exit 0), or the "
      "first difference (exit 1)");
  c->add_option("a", cmp->a, "a store")->required();
  c->add_option("b", cmp->b, "the other")->required();
  c->add_option("--reports", cmp->reports, "two report folders, compared file by file, byte for byte")
      ->expected(2);
  c->callback([cmp, &exit_code] { exit_code = run_compare(cmp->a, cmp->b, cmp->reports); });
}

}  // namespace moura::cli
