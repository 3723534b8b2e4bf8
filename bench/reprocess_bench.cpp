// `moura reprocess` (issue 15; docs/reprocess.md): one station, two months of a raw journal at 1 Hz (the
// simulator's frames written by RawJournal as the service writes them) and the synthetic observatory's
// IAGA-2002 day files; the wall time of one pass over both months against the two month runs in separate
// processes, in the same run, and `moura store compare` of the two stores (reports included).
//   bench_reprocess [days_per_month (default 7)] [folder (default build/bench-reprocess)]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <fmt/format.h>

#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/config.hpp"
#include "service/journal.hpp"
#include "service/synthetic_reference.hpp"
#include "support/simulated_journal.hpp"

namespace fs = std::filesystem;
using namespace moura;

namespace {

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

double cpu_of_children() {
  rusage u{};
  ::getrusage(RUSAGE_CHILDREN, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) * 1e-6;
}

struct Timed {
  double wall = 0, cpu = 0;
};

// Wall and CPU (user + system) seconds of a command: on a shared machine the CPU tells the work apart
// from the load.
Timed timed(const std::string& cmd) {
  const double c0 = cpu_of_children();
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = std::system(cmd.c_str());
  const Timed s{std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                cpu_of_children() - c0};
  if (rc != 0) {
    fmt::print(stderr, "failed ({}): {}\n", rc, cmd);
    std::exit(1);
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  const int days = argc > 1 ? std::atoi(argv[1]) : 7;
  const fs::path dir = argc > 2 ? fs::path(argv[2]) : fs::path(MOURA_BINARY_DIR) / "bench-reprocess";
  if (days < 1 || days > 28) {
    fmt::print(stderr, "days_per_month: 1 to 28\n");
    return 2;
  }
  fs::remove_all(dir);
  fs::create_directories(dir / "ref");
  Config config;
  const std::string shipped = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  if (const ConfigResult r = parse_config(read_all(shipped), shipped, config); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return 1;
  }
  config.station.name = "BENCH-1";
  config.station.activity.k9_nt = 500;
  config.station.activity.longitude_deg = 355.65;
  { std::ofstream(dir / "station.toml") << to_toml(config); }
  const TimeNs feb = *parse_iso8601("2013-02-01T00:00:00Z");
  const TimeNs first = feb - days * kNsPerDay, end = feb + days * kNsPerDay;
  std::string error;
  auto journal = RawJournal::open((dir / "raw").string(), "BENCH-1", error);
  if (!journal) {
    fmt::print(stderr, "{}\n", error);
    return 1;
  }
  Simulator sim(config.instrument, config.simulator);
  const std::uint64_t frames =
      test::journal_simulated_frames(*journal, sim, config.simulator.field, first, end);
  journal.reset();
  for (std::int64_t d = floor_div(first, kNsPerDay); d < floor_div(end, kNsPerDay); ++d) {
    const std::string date = format_iso8601(d * kNsPerDay).substr(0, 10);
    std::ofstream(dir / "ref" /
                  ("spt" + date.substr(0, 4) + date.substr(5, 2) + date.substr(8, 2) + "vmin.min"))
        << synthetic_iaga(config.simulator.field, "SPT", d, 1, INT64_MAX);
  }
  const std::string moura = std::string(MOURA_BINARY_DIR) + "/moura";
  const auto run = [&](const std::string& db, const std::string& reports, const std::string& more) {
    return timed(
        fmt::format("'{}' reprocess --config '{}' --journal '{}' --reference '{}' --db '{}' --report-dir "
                    "'{}' --log-level warn {} >/dev/null",
                    moura, (dir / "station.toml").string(), (dir / "raw").string(), (dir / "ref").string(),
                    (dir / db).string(), (dir / reports).string(), more));
  };
  const Timed one = run("one.sqlite", "one-reports", "");
  const Timed m1 = run("months.sqlite", "months-reports", "--month 2013-01");
  const Timed m2 = run("months.sqlite", "months-reports", "--month 2013-02");
  fmt::print("bench_reprocess: 1 station, 2 months of {} day(s) at 1 Hz ({} frames)\n", days, frames);
  fmt::print("  one pass over both months   {:8.2f} s wall {:8.2f} s CPU\n", one.wall, one.cpu);
  fmt::print("  --month 2013-01             {:8.2f} s wall {:8.2f} s CPU\n", m1.wall, m1.cpu);
  fmt::print("  --month 2013-02             {:8.2f} s wall {:8.2f} s CPU (restores month 1's checkpoint)\n",
             m2.wall, m2.cpu);
  fmt::print(
      "  the two month runs          {:8.2f} s wall {:8.2f} s CPU: {:.3f} x the one pass's wall, {:.3f} x "
      "its CPU\n",
      m1.wall + m2.wall, m1.cpu + m2.cpu, (m1.wall + m2.wall) / one.wall, (m1.cpu + m2.cpu) / one.cpu);
  std::fflush(stdout);
  const int same = std::system(fmt::format("'{}' store compare '{}' '{}' --reports '{}' '{}'", moura,
                                           (dir / "one.sqlite").string(), (dir / "months.sqlite").string(),
                                           (dir / "one-reports").string(), (dir / "months-reports").string())
                                   .c_str());
  return same == 0 ? 0 : 1;
}
