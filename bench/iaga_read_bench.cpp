// Reading a year of one-minute IAGA-2002 data (525,600 records, ≈ 37 MB, generated here) into
// X Y Z F, against `wc -l` on the same file in the same run.
// Goals (issue 2): ≥ 300 MB/s on one core, and within 3× of `wc -l`.
// Then the same year as 365 day files (issue 17: the cost was per file): `moura iaga info` and `moura iaga
// dump` as a user runs them, on the one file and on the 365, each against `wc -l` on the same files.
// Goal: ≤ 2.5× `wc -l` for `info` over the 365 files and over the one file alike; `dump` "at least as fast",
// read as the same bound.
//   build/bench/bench_iaga_read [--repeat N] [--keep FILE] [--moura PATH]
// --keep FILE keeps the year file and, beside it, the day files (moura-bench-days/).
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "bench/synthetic_year.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Wall time of a spawned command (as a user runs it), its output to /dev/null; exits on failure.
double time_spawn(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const auto t = Clock::now();
  pid_t pid;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  if (posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ) != 0) {
    std::perror(argv[0]);
    std::exit(1);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  posix_spawn_file_actions_destroy(&fa);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    fmt::print(stderr, "{} failed (status {})\n", args[0], status);
    std::exit(1);
  }
  return seconds_since(t);
}

double time_wc(const std::string& path) {
  return time_spawn({"wc", "-l", path});
}

struct ReadFigures {
  double seconds;
  std::size_t samples;
  double checksum;
};

ReadFigures time_read(const std::string& path) {
  const auto t = Clock::now();
  std::vector<moura::iaga::XyzSample> xyz;
  xyz.reserve(530'000);
  moura::iaga::XyzConverter conv;
  std::string header_error;
  moura::iaga::Sink sink;
  sink.on_header = [&](const moura::iaga::Header& h) {
    if (auto e = moura::iaga::XyzConverter::make(h, h.data_type(), path, conv)) header_error = e->to_string();
  };
  sink.on_records = [&](std::span<const moura::iaga::Record> b) { conv.convert(b, xyz); };
  const auto r = moura::iaga::read_stream(path, sink);
  const double s = seconds_since(t);
  if (!r || !header_error.empty()) {
    fmt::print(stderr, "read failed: {}{}\n", r ? "" : r.error->to_string(), header_error);
    std::exit(1);
  }
  double sum = 0;
  for (const auto& x : xyz)
    sum += x.x + x.z;
  return {s, xyz.size(), sum};
}

struct Medians {
  double a = 0, b = 0;  // seconds
};

// `a` and `b` run interleaved `repeat` times (so that both see the same machine state); the medians.
template <class A, class B>
Medians interleaved(int repeat, A&& a, B&& b) {
  std::vector<double> ta, tb;
  for (int i = 0; i < repeat; ++i) {
    ta.push_back(a());
    tb.push_back(b());
  }
  std::sort(ta.begin(), ta.end());
  std::sort(tb.begin(), tb.end());
  return {ta[ta.size() / 2], tb[tb.size() / 2]};
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 15;
  std::string keep;
  std::string moura = MOURA_BINARY_DIR "/moura";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc)
      repeat = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--keep") && i + 1 < argc)
      keep = argv[++i];
    else if (!std::strcmp(argv[i], "--moura") && i + 1 < argc)
      moura = argv[++i];
    else {
      fmt::print(stderr, "usage: {} [--repeat N] [--keep FILE] [--moura PATH]\n", argv[0]);
      return 2;
    }
  }
  const std::string path =
      keep.empty() ? (std::filesystem::temp_directory_path() / "moura-bench-year.min").string() : keep;
  const std::vector<moura::iaga::Record> year = moura::bench::synthetic_year({.gaps = true});
  moura::bench::write_year_file(path, year);
  const double mb = static_cast<double>(std::filesystem::file_size(path)) / 1e6;
  // Warm the page cache for both.
  time_wc(path);
  time_read(path);
  std::vector<double> wc, rd;
  ReadFigures last{};
  for (int i = 0; i < repeat; ++i) {  // interleaved, so that both see the same machine state
    wc.push_back(time_wc(path));
    last = time_read(path);
    rd.push_back(last.seconds);
  }
  std::sort(wc.begin(), wc.end());
  std::sort(rd.begin(), rd.end());
  const double wc_med = wc[wc.size() / 2], rd_med = rd[rd.size() / 2];
  fmt::print("file: {} ({:.1f} MB, {} records read into X Y Z F, checksum {:.2f})\n", path, mb, last.samples,
             last.checksum);
  fmt::print("{:<28} {:>10} {:>10} {:>12}\n", "", "median ms", "best ms", "MB/s (med)");
  fmt::print("{:<28} {:>10.2f} {:>10.2f} {:>12.0f}\n", "wc -l (process)", wc_med * 1e3, wc.front() * 1e3,
             mb / wc_med);
  fmt::print("{:<28} {:>10.2f} {:>10.2f} {:>12.0f}\n", "moura read -> XYZF", rd_med * 1e3, rd.front() * 1e3,
             mb / rd_med);
  const double ratio = rd_med / wc_med;
  fmt::print("ratio read/wc (median): {:.2f}  goal <= 3.00: {}   (best-of-{} ratio: {:.2f})\n", ratio,
             ratio <= 3.0 ? "met" : "NOT met", repeat, rd.front() / wc.front());
  fmt::print("throughput: {:.0f} MB/s  goal >= 300: {}\n", mb / rd_med,
             mb / rd_med >= 300 ? "met" : "NOT met");

  // The same year as 365 day files, through the command as a user runs it.
  if (!std::filesystem::exists(moura)) {
    fmt::print("many files: skipped ({} not built; --moura PATH)\n", moura);
  } else {
    const auto dir = std::filesystem::path(path).parent_path() / "moura-bench-days";
    std::filesystem::remove_all(dir);
    const std::vector<std::string> days = moura::bench::write_day_files(dir, year);
    std::uintmax_t bytes = 0;
    for (const std::string& d : days)
      bytes += std::filesystem::file_size(d);
    const auto with = [](std::vector<std::string> head, const std::vector<std::string>& files) {
      head.insert(head.end(), files.begin(), files.end());
      return head;
    };
    const std::vector<std::string> one{path};
    fmt::print("\nmany files: {} day files ({:.1f} MB) and the one file, `{}` as a user runs it\n",
               days.size(), static_cast<double>(bytes) / 1e6, moura);
    fmt::print("{:<34} {:>11} {:>11} {:>7}\n", "", "wc -l ms", "moura ms", "ratio");
    bool met = true, dump_met = true;
    for (const char* what : {"info", "dump"})
      for (const auto* files : {&days, &one}) {
        const auto wc_args = with({"wc", "-l"}, *files);
        const auto moura_args = with({moura, "iaga", what}, *files);
        time_spawn(wc_args);
        time_spawn(moura_args);
        const Medians m = interleaved(
            repeat, [&] { return time_spawn(wc_args); }, [&] { return time_spawn(moura_args); });
        const double r = m.b / m.a;
        (std::string(what) == "info" ? met : dump_met) &= r <= 2.5;
        fmt::print("{:<34} {:>11.2f} {:>11.2f} {:>7.2f}\n",
                   fmt::format("moura iaga {} ({})", what, files == &days ? "365 day files" : "one file"),
                   m.a * 1e3, m.b * 1e3, r);
      }
    fmt::print("goal: info <= 2.5x wc -l over the day files and the one file alike: {}\n",
               met ? "met" : "NOT met");
    fmt::print("goal: dump <= 2.5x wc -l over the day files and the one file alike: {}\n",
               dump_met ? "met" : "NOT met");
    if (keep.empty()) std::filesystem::remove_all(dir);  // with --keep FILE, the day files stay beside it
  }
  if (keep.empty()) std::filesystem::remove(path);
  return 0;
}
