// Raw frames at the speed of the disk (issue 15): one generated file of N days of 1 Hz frames (`moura
// simulate` from the synthetic field of config/moura-qm.toml; default 20 days), and in one run, each
// timed best of R (default 3) with its wall and CPU time:
//   - `wc -l` of the file (the baseline: reading the bytes and finding the line ends);
//   - in this process, read + parse + CRC of every line with the chunked reader, on one thread and
//     with one parsing thread per core;
//   - `moura calibrate` (its default threads, and --threads 1) into a calibrated CSV beside the raw file;
//   - `moura compare` (the same two ways) against the same field's minutes as an IAGA-2002 reference;
// and the ratios of the walls to `wc -l`'s. The machine is shared: the load average is printed, and
// the CPU times say what the work cost whatever the neighbours did.
//   bench_raw_frames [DAYS] [REPEATS] [MOURA]   (MOURA: another build's binary, e.g. the tree before a
//   change: its four command rows ("other:") beside this build's, each command run with both binaries
//   before the next; the in-process rows are this build's)
// Not a test: figures go to docs/benchmarks.md ("Raw frames at disk speed").
#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "fusion/reference_field.hpp"
#include "service/config.hpp"
#include "service/raw_frame_file.hpp"
#include "support/iaga_minutes.hpp"

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

struct Timing {
  int code = 0;
  double wall_s = 0, cpu_s = 0;
  long max_rss_kb = 0;
};

Timing run(const std::vector<std::string>& args, const std::string& stdout_to = "") {
  std::vector<std::string> a = args;
  std::vector<char*> argv;
  for (auto& s : a)
    argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!stdout_to.empty()) posix_spawn_file_actions_addopen(&fa, 1, stdout_to.c_str(), O_WRONLY | O_TRUNC, 0);
  Timing t;
  t.code = -1;
  const auto t0 = Clock::now();
  pid_t pid = 0;
  if (posix_spawn(&pid, a[0].c_str(), &fa, nullptr, argv.data(), environ) == 0) {
    int status = 0;
    rusage ru{};
    wait4(pid, &status, 0, &ru);
    t.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
    t.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    t.cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
              1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    t.max_rss_kb = ru.ru_maxrss;
  }
  posix_spawn_file_actions_destroy(&fa);
  return t;
}

double process_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Timing in_process(const std::function<int()>& f) {
  Timing t;
  const double c0 = process_cpu_s();
  const auto t0 = Clock::now();
  t.code = f();
  t.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  t.cpu_s = process_cpu_s() - c0;
  return t;
}

// Best of `repeats` by wall time (the run least disturbed by the neighbours); a failed run fails all.
Timing best_of(int repeats, const std::function<Timing()>& f) {
  Timing best;
  for (int i = 0; i < repeats; ++i) {
    const Timing t = f();
    if (t.code != 0) return t;
    if (i == 0 || t.wall_s < best.wall_s) best = t;
  }
  return best;
}

void write_reference(const std::string& path, const moura::Config& cfg, moura::TimeNs start, int days) {
  using namespace moura;
  std::ofstream os(path, std::ios::binary | std::ios::trunc);
  std::string text = test::xyzf_minutes_header("moura raw_frames_bench (synthetic)");
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(days) * 1440; ++k) {
    const TimeNs t = start + k * kNsPerMinute;
    const Vector3 b = synthetic_field(cfg.simulator.field, t);
    test::append_xyzf_minute(text, t, b[0], b[1], b[2]);
  }
  os << text;
}

double load_average() {
  double l[3] = {0, 0, 0};
  return getloadavg(l, 3) > 0 ? l[0] : -1;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace moura;
  const int days = argc > 1 ? std::atoi(argv[1]) : 20;
  const int repeats = argc > 2 ? std::max(1, std::atoi(argv[2])) : 3;
  const std::string this_moura = std::string(MOURA_BINARY_DIR) + "/moura";
  const bool other = argc > 3;
  const std::string moura_exe = other ? std::string(argv[3]) : this_moura;
  const std::string config_path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  Config cfg;
  if (!load_config(config_path, cfg)) return 1;
  const std::filesystem::path dir = std::filesystem::path(MOURA_BINARY_DIR) / "bench" / "raw-frames-data";
  std::filesystem::create_directories(dir);
  const std::string raw = (dir / fmt::format("raw-{}d.csv", days)).string();
  const std::string ref = (dir / fmt::format("spt-{}d.min", days)).string();
  const std::string cal = (dir / "calibrated.csv").string();
  const std::string result = (dir / "result.json").string();
  write_reference(ref, cfg, cfg.simulator.start, days);
  if (!std::filesystem::exists(raw)) {
    const Timing sim = run({this_moura, "simulate", "--config", config_path, "--out", raw, "--duration",
                            std::to_string(days * 86400 - 1)});
    std::printf("moura simulate: %.1f s (generation, not timed below)\n", sim.wall_s);
    if (sim.code != 0) return 1;
  }
  const double mb = static_cast<double>(std::filesystem::file_size(raw)) / 1e6;
  const double load_before = load_average();

  // The page cache warm for every pass: wc -l once first.
  (void)run({"/usr/bin/wc", "-l", raw}, "/dev/null");
  const Timing wc = best_of(repeats, [&] { return run({"/usr/bin/wc", "-l", raw}, "/dev/null"); });

  std::uint64_t frames = 0, bad = 0;
  const auto parse_with = [&](int workers) {
    return best_of(repeats, [&] {
      return in_process([&] {
        frames = 0;
        bad = 0;
        RawFrameSink sink{[&](const RawFrame&) { ++frames; }, [&](const Error&, bool) { ++bad; }};
        return read_raw_frames(raw, sink, RawFrameReadOptions{workers}) ? 0 : 1;
      });
    });
  };
  const Timing parse1 = parse_with(0);
  const int workers = default_parse_workers();
  const Timing parse_n = parse_with(workers);
  // The four commands of one binary; with a third argument, of this build's and of that one, each
  // command with both before the next, so that both see the same minute of the machine.
  struct Commands {
    Timing calibrate, calibrate1, compare1, compare;
  };
  const auto command = [&](const std::string& exe, int which) {
    switch (which) {
      case 0:
        return best_of(repeats, [&] {
          return run({exe, "calibrate", "--config", config_path, "--in", raw, "--out", cal}, "/dev/null");
        });
      case 1:
        return best_of(repeats, [&] {
          return run({exe, "calibrate", "--config", config_path, "--in", raw, "--out", cal, "--threads", "1"},
                     "/dev/null");
        });
      case 2:
        return best_of(repeats, [&] {
          return run({exe, "compare", "--config", config_path, "--raw", raw, "--reference", ref, "--out",
                      result, "--threads", "1"},
                     "/dev/null");
        });
      default:
        return best_of(repeats, [&] {
          return run(
              {exe, "compare", "--config", config_path, "--raw", raw, "--reference", ref, "--out", result},
              "/dev/null");
        });
    }
  };
  Commands ours, theirs;
  Timing* const ours_of[] = {&ours.calibrate, &ours.calibrate1, &ours.compare1, &ours.compare};
  Timing* const theirs_of[] = {&theirs.calibrate, &theirs.calibrate1, &theirs.compare1, &theirs.compare};
  for (int which = 0; which < 4; ++which) {
    *ours_of[which] = command(this_moura, which);
    if (other) *theirs_of[which] = command(moura_exe, which);
  }
  std::filesystem::remove(cal);

  std::printf(
      "%d days at 1 Hz: %llu frames (%llu bad lines), %.0f MB; best of %d; load average %.1f before, "
      "%.1f after\n",
      days, static_cast<unsigned long long>(frames), static_cast<unsigned long long>(bad), mb, repeats,
      load_before, load_average());
  std::printf("moura: %s%s%s\n", this_moura.c_str(), other ? "; other: " : "",
              other ? moura_exe.c_str() : "");
  std::printf("%-52s %8s %8s %8s %10s\n", "", "wall s", "CPU s", "MB/s", "× wc -l");
  const auto row = [&](const std::string& what, const Timing& t) {
    std::printf("%-52s %8.3f %8.3f %8.0f %10.2f%s\n", what.c_str(), t.wall_s, t.cpu_s, mb / t.wall_s,
                t.wall_s / wc.wall_s, t.code == 0 ? "" : "  (FAILED)");
  };
  row("wc -l", wc);
  row("read + parse + CRC, 1 thread", parse1);
  row(fmt::format("read + parse + CRC, {} parsing threads", workers), parse_n);
  const auto rows = [&](const Commands& c, const std::string& who) {
    const auto rss = [](const Timing& t) { return static_cast<double>(t.max_rss_kb) / 1024; };
    row(fmt::format("{}moura calibrate (max RSS {:.0f} MB)", who, rss(c.calibrate)), c.calibrate);
    row(fmt::format("{}moura compare (max RSS {:.0f} MB)", who, rss(c.compare)), c.compare);
    row(fmt::format("{}moura calibrate --threads 1 (max RSS {:.0f} MB)", who, rss(c.calibrate1)),
        c.calibrate1);
    row(fmt::format("{}moura compare --threads 1 (max RSS {:.0f} MB)", who, rss(c.compare1)), c.compare1);
  };
  rows(ours, "");
  if (other) rows(theirs, "other: ");
  const auto all_ok = [](const Commands& c) {
    return c.calibrate.code == 0 && c.compare.code == 0 && c.calibrate1.code == 0 && c.compare1.code == 0;
  };
  const bool ok =
      wc.code == 0 && parse1.code == 0 && parse_n.code == 0 && all_ok(ours) && (!other || all_ok(theirs));
  return ok ? 0 : 1;
}
