// Reading a year of one-minute IAGA-2002 data (525,600 records, ≈ 37 MB, generated here) into
// X Y Z F, against `wc -l` on the same file in the same run.
// Goals (issue 2): ≥ 300 MB/s on one core, and within 3× of `wc -l`.
//   build/bench/bench_iaga_read [--repeat N] [--keep FILE]
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

std::string header_line(const std::string& label, const std::string& value) {
  return fmt::format(" {:<23}{:<45}|\n", label, value);
}

// A year of plausible minute values: a daily variation, slow drifts and noise, a few gaps.
void generate(const std::string& path) {
  std::string out;
  out.reserve(40u << 20);
  out += header_line("Format", "IAGA-2002") + header_line("Source of Data", "moura benchmark (synthetic)") +
         header_line("Station Name", "San Pablo-Toledo") + header_line("IAGA CODE", "SPT") +
         header_line("Geodetic Latitude", "39.547") + header_line("Geodetic Longitude", "355.651") +
         header_line("Elevation", "922") + header_line("Reported", "XYZF") +
         header_line("Sensor Orientation", "XYZF") + header_line("Digital Sampling", "1 second") +
         header_line("Data Interval Type", "filtered 1-minute (00:15-01:45)") +
         header_line("Data Type", "definitive");
  out += moura::iaga::standard_column_line("SPT", {"X", "Y", "Z", "F"}, 4) + "\n";
  std::vector<moura::iaga::Record> recs;
  std::mt19937_64 rng(2013);
  std::normal_distribution<double> noise(0.0, 0.3);
  const moura::TimeNs t0 = *moura::parse_iso8601("2013-01-01T00:00:00Z");
  for (int i = 0; i < 525'600; ++i) {
    moura::iaga::Record r;
    r.time = t0 + static_cast<moura::TimeNs>(i) * moura::kNsPerMinute;
    const double day = std::sin(2 * M_PI * (i % 1440) / 1440.0);
    r.value = {26100.0 + 20 * day + noise(rng), -1090.0 + 8 * day + noise(rng),
               34980.0 - 5 * day + noise(rng), 0};
    r.value[3] = std::sqrt(r.value[0] * r.value[0] + r.value[1] * r.value[1] + r.value[2] * r.value[2]);
    for (double& v : r.value)
      v = std::round(v * 100) / 100;
    if (i % 10'007 == 0) r.gap[3] = moura::iaga::Gap::missing;
    recs.push_back(r);
  }
  moura::iaga::Header h;
  h.layout.columns = 4;
  moura::iaga::append_records(out, h, recs, "\n");
  std::ofstream(path, std::ios::binary) << out;
}

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

double time_wc(const std::string& path) {
  const auto t = Clock::now();
  pid_t pid;
  const char* argv[] = {"wc", "-l", path.c_str(), nullptr};
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  if (posix_spawnp(&pid, "wc", &fa, nullptr, const_cast<char* const*>(argv), environ) != 0) {
    std::perror("wc");
    std::exit(1);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  posix_spawn_file_actions_destroy(&fa);
  return seconds_since(t);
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

}  // namespace

int main(int argc, char** argv) {
  int repeat = 15;
  std::string keep;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc)
      repeat = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--keep") && i + 1 < argc)
      keep = argv[++i];
    else {
      fmt::print(stderr, "usage: {} [--repeat N] [--keep FILE]\n", argv[0]);
      return 2;
    }
  }
  const std::string path =
      keep.empty() ? (std::filesystem::temp_directory_path() / "moura-bench-year.min").string() : keep;
  generate(path);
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
  if (keep.empty()) std::filesystem::remove(path);
  return 0;
}
