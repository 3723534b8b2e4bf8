// A network's reprocessing through the schedulers of deploy/reprocess/ (ctest label `load`;
// deploy/reprocess/README.md): three simulated stations, each a raw journal of two months (the last day of
// January and the first of February 2013, 1 Hz) and its reference observatory's IAGA-2002 day files, run
// one job per station with the months in order under GNU parallel on this host and as a Slurm job array on
// a one-node Slurm of the test's own (munged, slurmctld, slurmd in the test's folder, on 127.0.0.1, ports of
// its own: deploy/reprocess/local-slurm.sh). Every station's store and reports must equal its single pass
// (`moura reprocess` without --month) byte for byte (`moura store compare --reports`), and the network
// summary of the scheduled stores that of the single passes. The wall times against the sum of the single
// passes are printed. Without Slurm or GNU parallel installed (deploy/install-deps.sh installs both), the
// part that needs it is skipped, saying so. The Slurm daemons are stopped in every exit path: by the
// fixture's destructor, and by local-slurm.sh's watcher when this process is gone however it ended.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/time.hpp"
#include "service/config.hpp"
#include "service/synthetic_reference.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

const char* const kStations[3] = {"NET-A", "NET-B", "NET-C"};
constexpr std::int64_t kFirstDay = 15736;  // 2013-01-31
constexpr int kDays = 2;                   // through 2013-02-01: two months

std::string q(const fs::path& p) {
  return "'" + p.string() + "'";
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A shell command line with its output in `log`; its exit code.
int run(const std::string& cmd, const fs::path& log) {
  const int status = std::system((cmd + " >" + q(log) + " 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool have(const char* program) {
  return std::system(
             ("command -v " + std::string(program) + " >/dev/null 2>&1 || test -x /usr/sbin/" + program)
                 .c_str()) == 0;
}

Config shipped_config() {
  Config c;
  const std::string path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  const ConfigResult r = parse_config(test::read_all(path), path, c);
  EXPECT_TRUE(r) << (r.error ? r.error->to_string() : "");
  return c;
}

// The stations, their journals and reference files; the single passes.
class ReprocessScheduler : public ::testing::Test {
 protected:
  void SetUp() override {
    scripts_ = fs::path(MOURA_SOURCE_DIR) / "deploy" / "reprocess";
    moura_ = test::moura_binary();
    std::string list;
    for (int i = 0; i < 3; ++i) {
      const std::string name = kStations[i];
      const fs::path sd = dir_ / name;
      fs::create_directories(sd / "raw");
      fs::create_directories(sd / "reference");
      Config c = shipped_config();
      c.station.name = name;
      c.station.store.path = (sd / "unused.db").string();
      c.station.store.raw_dir = (sd / "raw").string();
      c.station.report.dir = (sd / "unused-reports").string();
      c.simulator.seed = 11 + i;
      if (i == 1) {  // a storm on the second month's day at one station
        c.simulator.field.storm = true;
        c.simulator.field.storm_onset = *parse_iso8601("2013-02-01T04:00:00Z");
      }
      c.simulator.field.main_field_nt[1] += 150.0 * i;
      test::write_all(sd / "station.toml", to_toml(c));
      const std::string code = c.station.reference.observatory;
      // The journal: the simulator's frames, one file a UTC day with the CSV v1 header, as `moura serve`
      // writes them.
      const auto sim = test::run_moura("simulate --config " + q(sd / "station.toml") +
                                           " --start 2013-01-31T00:00:00Z --duration " +
                                           std::to_string(kDays * 86400) + " --out " + q(sd / "frames.csv"),
                                       dir_);
      ASSERT_EQ(sim.exit_code, 0) << sim.err;
      split_journal(sd / "frames.csv", sd / "raw", name);
      fs::remove(sd / "frames.csv");
      for (int d = 0; d < kDays; ++d) {
        const std::int64_t day = kFirstDay + d;
        const std::string date = format_iso8601(day * kNsPerDay).substr(0, 10);
        std::string lower = code;
        for (char& ch : lower)
          ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
        const std::string file =
            lower + date.substr(0, 4) + date.substr(5, 2) + date.substr(8, 2) + "vmin.min";
        test::write_all(sd / "reference" / file,
                        synthetic_iaga(c.simulator.field, code, day, 1, (day + 1) * kNsPerDay));
      }
      list += name + " " + name + "/station.toml " + name + "/raw " + name + "/reference\n";
      // The single pass: the whole journal at once.
      const auto t0 = Clock::now();
      const int rc = run(q(moura_) + " reprocess --config " + q(sd / "station.toml") + " --journal " +
                             q(sd / "raw") + " --reference " + q(sd / "reference") + " --db " +
                             q(sd / "single.sqlite") + " --report-dir " + q(sd / "single-reports"),
                         sd / "single.log");
      single_s_[name] = seconds_since(t0);
      ASSERT_EQ(rc, 0) << test::read_all(sd / "single.log");
    }
    test::write_all(dir_ / "stations.list", "# three simulated stations, two months each\n" + list);
  }

  static void split_journal(const fs::path& frames, const fs::path& raw, const std::string& name) {
    std::istringstream in(test::read_all(frames));
    std::string header, line;
    ASSERT_TRUE(std::getline(in, header));
    std::map<std::string, std::string> days;
    while (std::getline(in, line)) {
      // The simulator's span includes its end instant: the frame of the third day's first second is not kept.
      if (line.size() < 10 || line.compare(0, 10, "2013-02-02") == 0) continue;
      std::string& text = days[line.substr(0, 10)];
      if (text.empty()) text = header + "\n";
      text += line + "\n";
    }
    ASSERT_EQ(days.size(), static_cast<std::size_t>(kDays));
    for (const auto& [date, text] : days)
      test::write_all(raw / (name + "-" + date + ".csv"), text);
  }

  double single_sum() const {
    double s = 0;
    for (const auto& [name, t] : single_s_)
      s += t;
    return s;
  }

  // Every station under `out` equals its single pass: store and reports, byte for byte.
  void expect_equal_to_single_passes(const fs::path& out) {
    for (const char* name : kStations) {
      const fs::path sd = dir_ / name;
      const std::string months = test::read_all(out / name / "months.tsv");
      EXPECT_NE(months.find(std::string(name) + "\t2013-01\t"), std::string::npos) << months;
      EXPECT_NE(months.find(std::string(name) + "\t2013-02\t"), std::string::npos) << months;
      EXPECT_LT(months.find("\t2013-01\t"), months.find("\t2013-02\t")) << "months out of order:\n" << months;
      const int rc =
          run(q(moura_) + " store compare " + q(sd / "single.sqlite") + " " + q(out / name / "store.sqlite") +
                  " --reports " + q(sd / "single-reports") + " " + q(out / name / "reports"),
              out / (std::string(name) + ".compare"));
      EXPECT_EQ(rc, 0) << name << ": " << test::read_all(out / (std::string(name) + ".compare"));
    }
    // The network summary of the scheduled stores is that of the single passes (but for the file names).
    const auto summary = [&](const std::function<fs::path(const std::string&)>& db, const fs::path& to) {
      std::string args = "network-summary --json " + q(to);
      for (const char* name : kStations)
        args += " --db " + q(db(name));
      const auto r = test::run_moura(args, dir_);
      EXPECT_EQ(r.exit_code, 0) << r.err;
      json j = json::parse(test::read_all(to), nullptr, false);
      if (j.is_discarded() || !j.contains("stations")) return json();
      for (json& s : j["stations"])
        s.erase("db");
      return j;
    };
    const json single = summary([&](const std::string& n) { return dir_ / n / "single.sqlite"; },
                                dir_ / "single-summary.json");
    const json scheduled =
        summary([&](const std::string& n) { return out / n / "store.sqlite"; }, out / "summary.json");
    ASSERT_EQ(single["stations"].size(), 3u);
    EXPECT_EQ(single, scheduled);
  }

  // From the stations' months.tsv under `out`: the first month's start to the last one's end, and the sum of
  // every month's own wall time (what the same runs take one after the other).
  std::pair<double, double> span_and_sum(const fs::path& out) const {
    double first = 1e300, last = 0, sum = 0;
    for (const char* name : kStations) {
      std::istringstream in(test::read_all(out / name / "months.tsv"));
      std::string n, m;
      double a = 0, b = 0;
      int code = 0;
      while (in >> n >> m >> a >> b >> code) {
        first = std::min(first, a);
        last = std::max(last, b);
        sum += b - a;
      }
    }
    return {last - first, sum};
  }

  fs::path scripts_;
  std::string moura_;
  std::map<std::string, double> single_s_;
  test::TempDir dir_;
};

// The one-node Slurm of the test: started in SetUp's folder, stopped by the destructor (and by the
// watcher, should this process die first).
struct LocalSlurm {
  fs::path scripts, dir;
  bool started = false;
  ~LocalSlurm() {
    if (started)
      std::system((q(scripts / "local-slurm.sh") + " stop " + q(dir) + " >/dev/null 2>&1").c_str());
  }
};

TEST_F(ReprocessScheduler, ThreeStationsTwoMonthsEqualTheirSinglePassesUnderParallelAndSlurm) {
  ASSERT_FALSE(HasFatalFailure());
  std::string skipped;
  std::printf("reprocess: single passes %.2f s in all (", single_sum());
  for (const auto& [name, t] : single_s_)
    std::printf(" %s %.2f s", name.c_str(), t);
  std::printf(" )\n");

  // GNU parallel, two jobs (this machine's cores).
  if (have("parallel")) {
    const fs::path out = dir_ / "parallel";
    const auto t0 = Clock::now();
    const int rc = run("MOURA=" + q(moura_) + " " + q(scripts_ / "run-parallel.sh") + " -j 2 " +
                           q(dir_ / "stations.list") + " " + q(out),
                       dir_ / "parallel.log");
    const double wall = seconds_since(t0);
    ASSERT_EQ(rc, 0) << test::read_all(dir_ / "parallel.log") << test::read_all(out / "parallel.joblog");
    const auto [span, months] = span_and_sum(out);
    std::printf(
        "reprocess: GNU parallel -j 2: %.2f s wall, %.2f x the single passes' sum; the jobs' span %.2f s, "
        "their months' runs %.2f s in all\n",
        wall, wall / single_sum(), span, months);
    expect_equal_to_single_passes(out);
  } else {
    skipped += "GNU parallel is not installed (Debian: parallel); ";
  }

  // Slurm: a job array of three tasks on a one-node Slurm of the test's own.
  if (have("slurmctld") && have("slurmd") && have("munged") && have("sbatch")) {
    LocalSlurm slurm{scripts_, dir_ / "slurm"};
    // slurmctld on port, slurmd on port + 1; tests/deploy/reprocess_scripts.sh takes port + 2 and + 3 of
    // the same form, so that the two never meet when ctest runs them side by side.
    const int port = 20000 + 4 * static_cast<int>(getpid() % 2000);
    const auto t0 = Clock::now();
    const int up = run(q(scripts_ / "local-slurm.sh") + " start " + q(slurm.dir) + " " +
                           std::to_string(port) + " " + std::to_string(getpid()) + " 300",
                       dir_ / "slurm-start.log");
    slurm.started = true;
    ASSERT_EQ(up, 0) << "a one-node Slurm cannot start here:\n" << test::read_all(dir_ / "slurm-start.log");
    const double up_s = seconds_since(t0);
    const fs::path out = dir_ / "slurm-out";
    const auto t1 = Clock::now();
    const int rc = run("SLURM_CONF=" + q(slurm.dir / "slurm.conf") + " MOURA=" + q(moura_) + " " +
                           q(scripts_ / "submit-slurm.sh") + " --wait --timeout 120 " +
                           q(dir_ / "stations.list") + " " + q(out),
                       dir_ / "slurm-submit.log");
    const double wall = seconds_since(t1);
    std::string task_logs;
    for (const auto& e : fs::directory_iterator(fs::exists(out) ? out : dir_.path()))
      if (e.path().filename().string().rfind("moura-reprocess-", 0) == 0)
        task_logs += e.path().string() + ":\n" + test::read_all(e.path());
    ASSERT_EQ(rc, 0) << test::read_all(dir_ / "slurm-submit.log") << task_logs;
    const auto [span, months] = span_and_sum(out);
    std::printf(
        "reprocess: Slurm (1 node, %d CPUs): up in %.2f s; submit-slurm.sh --wait %.2f s wall (%.2f x the "
        "single passes' sum); the tasks' span %.2f s, their months' runs %.2f s in all\n",
        static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN)), up_s, wall, wall / single_sum(), span, months);
    expect_equal_to_single_passes(out);
  } else {
    skipped += "Slurm is not installed (Debian: slurm-wlm, munge); ";
  }
  if (!skipped.empty()) GTEST_SKIP() << skipped << "the rest passed";
}

}  // namespace
}  // namespace moura
