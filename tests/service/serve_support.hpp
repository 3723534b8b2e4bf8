// Fixtures of the tests that drive the real `moura serve` (serve_test, fault_test, load_test): the
// shipped configuration made into a test station, a reference observatory on 127.0.0.1 serving the
// synthetic field, DDS participants on the test's own domain, the store read back, the raw journal
// replayed through the very Comparison the service runs.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "fusion/comparison.hpp"
#include "fusion/raw_frame.hpp"
#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/rows.hpp"
#include "service/store.hpp"
#include "service/synthetic_reference.hpp"
#include "support/reference_server.hpp"
#include "test_support.hpp"

namespace moura::test {

using Clock = std::chrono::steady_clock;

inline Config shipped_config() {
  Config c;
  const std::string path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  const ConfigResult r = parse_config(read_all(path), path, c);
  EXPECT_TRUE(r) << (r.error ? r.error->to_string() : "");
  return c;
}

struct Station {
  TempDir& dir;
  Config config;
  std::filesystem::path config_path, db, raw;
  Station(TempDir& d, double speed, const std::string& base_url) : dir(d), config(shipped_config()) {
    StationConfig& st = config.station;
    st.name = "TEST-1";
    db = dir / "moura.db";
    raw = dir / "raw";
    st.store.path = db.string();
    st.store.raw_dir = raw.string();
    st.store.checkpoint_s = 600;
    st.report.dir = (dir / "reports").string();
    st.dds.domain_id = test_domain_id();
    st.input.kind = InputKind::simulator;
    st.input.start = parse_iso8601("2013-02-21T00:00:00Z");
    st.input.speed = speed;
    st.reference.base_url = base_url;
    st.reference.poll_s = 600;
    st.reference.backfill_days = 1;
    st.reference.attempts = 2;
    st.reference.backoff_initial_s = 0.1;
    st.reference.backoff_max_s = 0.2;
    st.reference.http.stall_time_s = 1;
    st.reference.http.total_timeout_s = 5;
    write();
  }
  void write() {
    config_path = dir / "station.toml";
    write_all(config_path, to_toml(config));
  }
  std::vector<std::string> serve_args() const { return {"serve", "--config", config_path.string()}; }
};

inline std::unique_ptr<dds::Participant> participant() {
  dds::DdsConfig c;
  c.domain_id = test_domain_id();
  std::string error;
  auto p = dds::Participant::create(c, error);
  EXPECT_TRUE(p) << error;
  return p;
}

// Takes samples of one topic until `enough` says so or the time is up. Strings in a sample point
// into the reader's loan: `copy` makes what the test keeps while the sample is still lent.
template <class T, class Out>
std::vector<Out> take(dds::Reader& r, double seconds, const std::function<Out(const T&)>& copy,
                      std::size_t enough) {
  std::vector<Out> out;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end && out.size() < enough) {
    void* buf[64] = {};
    dds_sample_info_t info[64];
    const dds_return_t n = dds_take(r.handle(), buf, info, 64, 64);
    for (dds_return_t i = 0; i < n; ++i)
      if (info[i].valid_data) out.push_back(copy(*static_cast<const T*>(buf[i])));
    if (n > 0)
      dds_return_loan(r.handle(), buf, n);
    else
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return out;
}

inline std::unique_ptr<Store> open_store(const std::filesystem::path& db) {
  std::string error;
  auto s = Store::open(db.string(), error, true);
  EXPECT_TRUE(s) << error;
  return s;
}

// The store's latest minute, when the service has made the file and stored one.
inline std::optional<TimeNs> last_minute(const std::filesystem::path& db, bool need_checkpoint = false) {
  if (!std::filesystem::exists(db)) return std::nullopt;
  std::string error;
  auto s = Store::open(db.string(), error, true);
  if (!s) return std::nullopt;
  if (need_checkpoint && !s->state("checkpoint.meta")) return std::nullopt;
  return s->last_minute("TEST-1");
}

inline bool wait_for(double seconds, const std::function<bool()>& done) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return done();
}

// Every line of the raw journal, in the order received (its files are one UTC day each, named so
// that their order is the days'), without the files' headers.
inline std::vector<std::string> journal_lines(const std::filesystem::path& raw) {
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(raw))
    files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<std::string> out;
  for (const auto& f : files) {
    std::istringstream in(read_all(f));
    for (std::string line; std::getline(in, line);)
      if (!line.empty() && line.rfind("time_utc,", 0) != 0) out.push_back(line);
  }
  return out;
}

// The minutes that raw lines give through the Comparison the service runs, as the store's rows,
// keyed by time. Minutes do not depend on the reference, so none is given.
inline std::map<TimeNs, MinuteRow> replay_minutes(const Config& config,
                                                  const std::vector<std::string>& lines) {
  ComparisonOutputs outputs{
      .samples = false, .minutes = true, .comparisons = false, .offset_drift = false, .storms = false};
  Comparison c(config.instrument, config.comparison, config.station.reference.observatory, outputs);
  std::map<TimeNs, MinuteRow> out;
  const auto drain = [&] {
    while (auto m = c.pop_minute())
      out[m->time] = minute_row(config.station.name, *m);
  };
  for (const std::string& line : lines) {
    RawFrame f;
    if (const auto e = parse_raw_frame(line, f))
      c.reject_line(e->crc);
    else
      c.push_frame(f);
    drain();
  }
  return out;
}

// Equal to the bit, or within 1e-9 relative (NaN equals NaN: an axis without enough data).
inline bool same_value(double a, double b) {
  if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
  return a == b || std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(a));
}

// "" when the stored row equals the replayed one, else what differs.
inline std::string row_difference(const MinuteRow& stored, const MinuteRow& replayed) {
  std::string out;
  const auto check = [&](const char* name, double a, double b) {
    if (!same_value(a, b))
      out += std::string(name) + " " + std::to_string(a) + " != " + std::to_string(b) + "; ";
  };
  for (std::size_t k = 0; k < 3; ++k) {
    check("b1", stored.b1[k], replayed.b1[k]);
    check("b2", stored.b2[k], replayed.b2[k]);
  }
  check("tmp1", stored.tmp1, replayed.tmp1);
  check("tmp2", stored.tmp2, replayed.tmp2);
  check("coverage", stored.coverage, replayed.coverage);
  return out;
}

// Resident memory now (VmRSS of /proc/<pid>/status), in KiB; 0 when the process is gone.
inline long rss_kib(pid_t pid) {
  std::istringstream in(read_all("/proc/" + std::to_string(pid) + "/status"));
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

}  // namespace moura::test
