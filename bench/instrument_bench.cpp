// The instrument model's speed (issue 3): a 1 Hz, 30-day raw frame file (2,592,000 frames, generated
// here by the simulator from config/moura-qm.toml, Table 13's error rates), then, in the same run:
//  1. the calibration arithmetic alone on frames already in memory (goal ≥ 2 M frames/s, one core);
//  2. reading and parsing the file without calibrating (service/raw_frame_file + fusion/raw_frame);
//  3. `moura calibrate` end to end (spawned, as a user runs it): goal within 2× of 2;
//  and the peak memory of 3 on the 30-day file against a 1-day file (constant in file length).
//   build/bench/bench_instrument [--repeat N] [--file RAW.csv] [--moura PATH]
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "fusion/calibrator.hpp"
#include "fusion/frame_check.hpp"
#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/config.hpp"
#include "service/raw_frame_file.hpp"

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

bool generate(const moura::Config& c, const std::string& path, std::uint64_t frames) {
  moura::Simulator sim(c.instrument, c.simulator);
  moura::BufferedOutput out(path);
  if (!out.ok()) return false;
  out.buffer() += moura::kRawFrameHeader;
  out.buffer() += '\n';
  for (std::uint64_t k = 0; k < frames; ++k) {
    const moura::TimeNs t = c.simulator.start + static_cast<moura::TimeNs>(k) * moura::kNsPerSecond;
    sim.append_lines(out.buffer(), sim.next(t, moura::synthetic_field(c.simulator.field, t)));
    out.maybe_flush();
  }
  return out.close();
}

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Spawned {
  double seconds = 0;
  double cpu_seconds = 0;  // user + system of the child
  long max_rss_kb = 0;
  int status = -1;
};

Spawned spawn(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  Spawned s;
  const auto t0 = Clock::now();
  pid_t pid;
  if (posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return s;
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  s.seconds = seconds_since(t0);
  s.max_rss_kb = ru.ru_maxrss;
  s.cpu_seconds = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                  1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  s.status = status;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 5;
  std::string file = std::string(MOURA_BINARY_DIR) + "/bench/raw-30d.csv";
  std::string moura = std::string(MOURA_BINARY_DIR) + "/moura";
  const std::string config_path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--repeat") repeat = std::max(1, std::atoi(argv[i + 1]));
    if (a == "--file") file = argv[i + 1];
    if (a == "--moura") moura = argv[i + 1];
  }
  moura::Config config;
  if (auto r = moura::load_config(config_path, config); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return 2;
  }
  constexpr std::uint64_t kFrames = 30ull * 86400;
  if (!std::filesystem::exists(file)) {
    fmt::print("generating {} ({} frames)...\n", file, kFrames);
    const auto t0 = Clock::now();
    if (!generate(config, file, kFrames)) return 1;
    fmt::print("  {:.1f} s\n", seconds_since(t0));
  }
  const std::string day_file = file + ".1d.csv";
  if (!std::filesystem::exists(day_file) && !generate(config, day_file, 86400)) return 1;
  const double mb = static_cast<double>(std::filesystem::file_size(file)) / 1e6;

  // 1. Calibration arithmetic on frames in memory: the first 100,000 frames, 26 times over.
  std::vector<moura::RawFrame> frames;
  frames.reserve(100'000);
  moura::RawFrameSink keep;
  keep.on_frame = [&](const moura::RawFrame& f) {
    if (frames.size() < 100'000) frames.push_back(f);
  };
  moura::read_raw_frames(day_file, keep);
  const moura::Calibrator calibrator(config.instrument);
  std::vector<double> arith;
  double sink = 0;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = Clock::now();
    std::uint64_t n = 0;
    for (int pass = 0; pass < 26; ++pass)
      for (const moura::RawFrame& f : frames) {
        const moura::CalibratedSample s = calibrator.calibrate(f, 0, 0);
        sink += s.b[0][0] + s.b[1][2];
        ++n;
      }
    arith.push_back(static_cast<double>(n) / seconds_since(t0));
  }
  // The frame check alone, for the record.
  std::vector<double> check;
  for (int r = 0; r < repeat; ++r) {
    moura::FrameChecker checker(config.instrument);
    const auto t0 = Clock::now();
    std::uint64_t n = 0;
    for (int pass = 0; pass < 26; ++pass) {
      for (moura::RawFrame f : frames) {
        f.seq = static_cast<std::uint32_t>(n);
        f.time = static_cast<moura::TimeNs>(n + 1) * moura::kNsPerSecond;
        sink += checker.push(f).suppressed;
        ++n;
      }
    }
    check.push_back(static_cast<double>(n) / seconds_since(t0));
  }

  // 2 and 3, interleaved.
  std::vector<double> read_s, cal_s, read_cpu, cal_cpu, one_s, one_cpu;
  long rss_30d = 0;
  for (int r = 0; r < repeat; ++r) {
    std::uint64_t seqs = 0, bad = 0;
    moura::RawFrameSink count;
    count.on_frame = [&](const moura::RawFrame& f) { seqs += f.seq; };
    count.on_bad_line = [&](const moura::Error&, bool) { ++bad; };
    const auto t0 = Clock::now();
    const double c0 = thread_cpu_seconds();
    const auto res = moura::read_raw_frames(file, count);
    read_cpu.push_back(thread_cpu_seconds() - c0);
    read_s.push_back(seconds_since(t0));
    if (!res) {
      fmt::print(stderr, "{}\n", res.error->to_string());
      return 1;
    }
    sink += static_cast<double>(seqs + bad);
    const Spawned s =
        spawn({moura, "calibrate", "--config", config_path, "--in", file, "--out", "/dev/null"});
    if (s.status != 0) {
      fmt::print(stderr, "moura calibrate failed (status {})\n", s.status);
      return 1;
    }
    cal_s.push_back(s.seconds);
    cal_cpu.push_back(s.cpu_seconds);
    const Spawned one = spawn(
        {moura, "calibrate", "--config", config_path, "--in", file, "--out", "/dev/null", "--threads", "1"});
    if (one.status != 0) return 1;
    one_s.push_back(one.seconds);
    one_cpu.push_back(one.cpu_seconds);
    rss_30d = std::max(rss_30d, s.max_rss_kb);
  }
  const Spawned day =
      spawn({moura, "calibrate", "--config", config_path, "--in", day_file, "--out", "/dev/null"});

  fmt::print("file: {} ({:.0f} MB, {} frames at 1 Hz over 30 days)\n", file, mb, kFrames);
  fmt::print("calibration arithmetic: median {:.2f} M frames/s (goal >= 2), {} runs of 2.6 M frames\n",
             median(arith) / 1e6, repeat);
  fmt::print("frame check alone:      median {:.2f} M frames/s\n", median(check) / 1e6);
  fmt::print("read + parse only:      median {:.2f} s wall, {:.2f} s CPU ({:.0f} MB/s, {:.2f} M frames/s)\n",
             median(read_s), median(read_cpu), mb / median(read_s),
             static_cast<double>(kFrames) / median(read_s) / 1e6);
  fmt::print("moura calibrate:        median {:.2f} s wall, {:.2f} s CPU (2 threads; output to /dev/null)\n",
             median(cal_s), median(cal_cpu));
  fmt::print("moura calibrate --threads 1: median {:.2f} s wall, {:.2f} s CPU\n", median(one_s),
             median(one_cpu));
  fmt::print(
      "ratio calibrate / read+parse: {:.2f} wall (2 threads), {:.2f} wall and {:.2f} CPU (1 thread); goal <= "
      "2\n",
      median(cal_s) / median(read_s), median(one_s) / median(read_s), median(one_cpu) / median(read_cpu));
  fmt::print("peak RSS of moura calibrate: {} kB on 30 days, {} kB on 1 day\n", rss_30d, day.max_rss_kb);
  if (sink == 0.123456) fmt::print(" ");  // keeps the loops from being optimised away
  return 0;
}
