#include "service/service.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "fusion/comparison.hpp"
#include "fusion/frame_check.hpp"
#include "fusion/raw_frame.hpp"
#include "intermagnet/reference_client.hpp"
#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/input.hpp"
#include "service/journal.hpp"
#include "service/reference_sync.hpp"
#include "service/report.hpp"
#include "service/rows.hpp"
#include "service/sim_source.hpp"
#include "service/store.hpp"

namespace moura {

namespace fs = std::filesystem;
namespace im = intermagnet;
using Json = nlohmann::json;

namespace {

constexpr std::array<const char*, kAxisCount> kAxisNames{"X1", "Y1", "Z1", "X2", "Y2", "Z2"};
constexpr const char* kCheckpointMeta = "checkpoint.meta";
constexpr const char* kCheckpointState = "checkpoint.comparison";
constexpr int kCheckpointVersion = 1;
constexpr const char* kReportState = "report.last_day";

// Cumulative suppression counts, flattened: [axis × reason] then the whole-frame drops.
constexpr std::size_t kFrameDrops = 5;  // malformed, crc, repeat, time_backwards, frames_missing
constexpr std::size_t kCounts = kAxisCount * kAxisReasonCount + kFrameDrops;
using Counts = std::array<std::uint64_t, kCounts>;

Counts counts_of(const FrameCheckStats& s) {
  Counts c{};
  for (std::size_t i = 0; i < kAxisCount; ++i)
    for (std::size_t k = 0; k < kAxisReasonCount; ++k)
      c[i * kAxisReasonCount + k] = s.axis[i][k];
  std::size_t b = kAxisCount * kAxisReasonCount;
  c[b++] = s.malformed;
  c[b++] = s.crc;
  c[b++] = s.repeat;
  c[b++] = s.time_backwards;
  c[b++] = s.frames_missing;
  return c;
}

// (axis, reason) of a flattened count: whole-frame drops are stored with axis "frame".
std::pair<std::string, std::string> count_name(std::size_t j) {
  if (j < kAxisCount * kAxisReasonCount)
    return {kAxisNames[j / kAxisReasonCount],
            std::string(to_string(static_cast<AxisReason>(j % kAxisReasonCount)))};
  static constexpr std::array<const char*, kFrameDrops> kDrops{"malformed", "crc", "repeat", "time_backwards",
                                                               "frames_missing"};
  return {"frame", kDrops[j - kAxisCount * kAxisReasonCount]};
}

std::unique_ptr<input::LineSource> open_input(const InputSettings& in, std::string& error) {
  switch (in.kind) {
    case InputKind::file:
      return input::open_file(in.path);
    case InputKind::follow:
      return input::follow_file(in.path, true);
    case InputKind::tcp:
      return input::tcp_client(in.host, in.port);
    case InputKind::serial:
      if (std::string why = input::check_serial_settings(in.serial); !why.empty()) {
        error = "[input] " + why;
        return nullptr;
      }
      return input::serial_port(in.path, in.serial);
    case InputKind::simulator:
      break;
  }
  error = fmt::format("[input] kind '{}' is not an instrument input", to_string(in.kind));
  return nullptr;
}

// A DDS string field points into `s` until the sample is written: never a temporary, whose buffer
// is gone by then (a temporary's text, read by dds_write, was an AddressSanitizer finding).
char* text(const std::string& s) {
  return const_cast<char*>(s.c_str());
}
char* text(std::string&&) = delete;

}  // namespace

std::string state_fingerprint(const Config& config) {
  // The effective TOML of a default configuration with only these set: the value of earlier versions,
  // so that a station upgraded in place keeps its checkpoint.
  Config c;
  c.instrument = config.instrument;
  c.comparison = config.comparison;
  c.station.name = config.station.name;
  c.station.reference.observatory = config.station.reference.observatory;
  return fmt::format("{:08x}", crc32_of(to_toml(c)));
}

struct Service::Impl {
  ServiceOptions o;
  Config config;  // as started; the reloadable parts are in `live` below
  std::string station, observatory;
  ServiceClock clock;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  std::unique_ptr<StoreWriter> writer;
  std::unique_ptr<RawJournal> journal;
  std::unique_ptr<dds::Participant> participant;
  std::unique_ptr<dds::Writer> w_sample, w_minute, w_reference, w_comparison, w_estimate, w_storm, w_health,
      w_report;
  std::unique_ptr<input::LineSource> source;
  std::unique_ptr<Comparison> comparison;

  // Restart state.
  std::optional<RawJournal::Position> replay_from;
  std::uint64_t skip_input_lines = 0;  // file inputs: lines already consumed before the restart
  bool file_input = false;
  std::vector<ReferenceRow> stored_reference;

  // Fusion thread state.
  std::uint64_t input_lines = 0;  // lines taken from the input (file inputs resume after them)
  TimeNs last_frame_time = 0;
  TimeNs line_received = 0;            // host UTC when the line being handled was taken from the input
  std::vector<SampleRow> sample_rows;  // published, not yet handed to the store
  std::uint32_t last_seq = 0;
  bool have_frame = false;
  std::int64_t last_day = 0;
  std::int64_t checkpoint_key = INT64_MIN;
  Counts counts_at_checkpoint{};
  std::array<std::optional<StormEvent>, Comparison::kStormStreams> open_published;
  std::int64_t pruned_day = INT64_MIN;
  std::set<std::pair<std::string, TimeNs>> logged_onsets;

  // Shared with other threads.
  mutable std::mutex mu;
  std::condition_variable cv;
  std::atomic<bool> stopping{false};
  std::atomic<bool> done{false};
  std::atomic<std::int64_t> heartbeat_ns{0};
  ReferenceSettings reference_settings;  // reloadable
  StoreSettings store_settings;          // retention and frame_samples are reloadable
  ReportSettings report_settings;
  bool reference_changed = false;
  std::vector<im::ReferenceMinute> reference_queue;
  std::string fetch_error, input_error;
  TimeNs last_reference = 0;
  ServiceCounters counters;

  // Health.
  std::chrono::steady_clock::time_point last_health{};
  std::uint64_t frames_at_health = 0;
  TimeNs clock_at_health = 0;
  double frame_rate_hz = 0;

  std::thread fusion_thread, reference_thread, report_thread;
  std::int64_t next_report_day = INT64_MIN;
  std::atomic<bool> report_running{false};
  bool stopped = false;

  void beat() {
    heartbeat_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::steady_clock::now().time_since_epoch())
                       .count();
  }

  // ---------------------------------------------------------------- fusion thread
  void fusion_loop() {
    beat();
    if (!stored_reference.empty()) {
      for (const ReferenceRow& r : stored_reference)
        comparison->push_reference(r.time, r.x, r.y, r.z, r.f);
      last_reference = stored_reference.back().time;
      stored_reference.clear();
      drain_outputs(true);
    }
    if (replay_from && journal) {
      std::string error;
      const std::int64_t n = journal->replay(
          *replay_from, [&](std::string_view line) { handle_line(line, true); }, error);
      if (n < 0)
        spdlog::error("replay: {}", error);
      else
        spdlog::info("replay: {} line(s) received after the checkpoint processed again", n);
      std::lock_guard l(mu);
      counters.replayed_lines = n > 0 ? static_cast<std::uint64_t>(n) : 0;
      // A file input gives those lines again: they are passed over. A live source (and the
      // simulator, which resumes after the last frame) does not.
      if (file_input) skip_input_lines += counters.replayed_lines;
    }
    std::string line;
    bool ended = false;
    while (!stopping) {
      beat();
      drain_references();
      const input::Status st = source->next(line, 0.05);
      if (st == input::Status::line) {
        line_received = host_utc_ns();
        input_recovered();
        if (skip_input_lines > 0) {
          --skip_input_lines;
          ++input_lines;
          continue;
        }
        handle_line(line, false);
        // Take what else is there at once, without the housekeeping between lines.
        for (int k = 0; k < 255 && !stopping; ++k) {
          if (source->next(line, 0) != input::Status::line) break;
          line_received = host_utc_ns();
          if (skip_input_lines > 0) {
            --skip_input_lines;
            ++input_lines;
            continue;
          }
          handle_line(line, false);
        }
      } else if (st == input::Status::end) {
        ended = true;
        break;
      } else if (st == input::Status::error) {
        std::lock_guard l(mu);
        if (input_error != source->error()) spdlog::warn("input {}: {}", source->name(), source->error());
        input_error = source->error();
      }
      housekeeping();
    }
    // The end: what arrived from the reference meanwhile, then a checkpoint of where we are.
    drain_references();
    checkpoint();
    publish_health();
    if (ended) spdlog::info("input {} ended after {} line(s)", source->name(), input_lines);
    done = true;
    cv.notify_all();
  }

  // Lines come again (a TCP link back, a followed file that reappeared): Health stops naming the
  // input's old trouble. A journal that cannot be written keeps its error until it can.
  void input_recovered() {
    std::lock_guard l(mu);
    if (input_error.empty() || !source->error().empty() || (journal && !journal->error().empty())) return;
    spdlog::info("input {}: receiving again", source->name());
    input_error.clear();
  }

  void handle_line(std::string_view line, bool replaying) {
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    ++input_lines;
    if (line.empty()) return;
    if (line.rfind("time_utc,", 0) == 0) return;  // a header (a file input's first line)
    RawFrame f;
    const std::optional<FrameError> e = parse_raw_frame(line, f);
    if (!e) {
      // The checkpoint of a period is taken before its first frame is processed, at the journal's
      // position before that frame's line: a replay starts exactly there.
      const std::int64_t key =
          floor_div(f.time, static_cast<std::int64_t>(store_settings.checkpoint_s * 1e9));
      if (have_frame && key != checkpoint_key && !replaying) checkpoint();
      checkpoint_key = key;
      last_day = floor_div(f.time, kNsPerDay);
    }
    std::unique_lock l(mu);
    ++counters.lines;
    if (replaying) ++counters.replayed_lines;
    if (e) {
      ++counters.bad_lines;
      comparison->reject_line(e->crc);
    } else {
      ++counters.frames;
      comparison->push_frame(f);
      last_frame_time = f.time;
      last_seq = f.seq;
      have_frame = true;
    }
    // The frame's CalibratedSample goes out at once; then the line goes into the raw journal, and
    // only then is anything made from it handed to the store. A crash in between loses what is in
    // memory only, which the checkpoint and the journal make again, and at most this one sample's
    // line, which a crash just before the read would have lost as well.
    publish_samples_locked(replaying);
    if (!replaying && journal) {
      l.unlock();
      const bool written = journal->append(line, last_day);
      l.lock();
      if (!written) {
        if (input_error != journal->error()) spdlog::error("raw journal: {}", journal->error());
        input_error = journal->error();
      }
    }
    drain_outputs_locked(replaying);
  }

  void drain_references() {
    std::vector<im::ReferenceMinute> q;
    {
      std::lock_guard l(mu);
      q.swap(reference_queue);
    }
    if (q.empty()) return;
    std::lock_guard l(mu);
    for (const im::ReferenceMinute& m : q) {
      comparison->push_reference(m.time, m.x, m.y, m.z, m.f);
      last_reference = std::max(last_reference, m.time);
    }
    drain_outputs_locked(false);
  }

  void drain_outputs(bool replaying) {
    std::lock_guard l(mu);
    drain_outputs_locked(replaying);
  }

  // The calibrated samples on DDS (not in a replay); their rows wait for drain_outputs_locked.
  void publish_samples_locked(bool replaying) {
    while (auto s = comparison->pop_sample()) {
      if (!replaying) publish_sample(*s);
      if (store_settings.frame_samples)
        sample_rows.push_back({station, s->time, s->seq, s->b[0], s->b[1], s->flags});
    }
  }

  void drain_outputs_locked(bool replaying) {
    publish_samples_locked(replaying);
    for (SampleRow& r : sample_rows)
      writer->push([r = std::move(r)](Store& st) { return st.put_sample(r); });
    sample_rows.clear();
    bool new_minute = false;
    while (auto m = comparison->pop_minute()) {
      new_minute = true;
      ++counters.minutes;
      const MinuteRow r = minute_row(station, *m);
      writer->push([r](Store& st) { return st.put_minute(r); });
      moura_MinuteSample d{};
      d.station = text(station);
      d.time_ns = m->time;
      for (std::size_t k = 0; k < 3; ++k) {
        d.b1[k] = m->b[0][k];
        d.b2[k] = m->b[1][k];
      }
      d.tmp1 = m->tmp1;
      d.tmp2 = m->tmp2;
      d.coverage = static_cast<float>(m->coverage);
      w_minute->write(&d);
    }
    while (auto c = comparison->pop_comparison()) {
      ++counters.comparisons;
      const ComparisonRow r = comparison_row(station, *c);
      writer->push([r](Store& st) { return st.put_comparison(r); });
      moura_Comparison d{};
      d.station = text(station);
      d.time_ns = c->time;
      for (std::size_t k = 0; k < 3; ++k) {
        d.reference[k] = r.reference[k];
        d.sensor1[k] = r.sensor1[k];
        d.sensor2[k] = r.sensor2[k];
      }
      for (std::size_t k = 0; k < 6; ++k)
        d.residual[k] = r.residual[k];
      d.clock_offset_s = config.comparison.clock_offset_s;
      w_comparison->write(&d);
    }
    while (auto e = comparison->pop_offset_drift()) {
      ++counters.estimates;
      const EstimateRow r = estimate_row(station, *e);
      writer->push([r](Store& st) { return st.put_estimate(r); });
      moura_OffsetDriftEstimate d{};
      d.station = text(station);
      d.axis = text(r.axis);
      d.time_ns = r.time;
      d.eq22_ppm_per_c = r.eq22_ppm_per_c;
      d.per_c = r.per_c;
      d.stderr_per_c = r.stderr_per_c;
      d.bias_nt = r.bias_nt;
      d.temperature_span_c = r.temperature_span_c;
      d.n = static_cast<std::uint32_t>(r.n);
      d.status = text(r.status);
      w_estimate->write(&d);
    }
    while (auto e = comparison->pop_storm()) {
      publish_storm(*e);
      for (auto& p : open_published)
        if (p && p->source == e->source && p->onset == e->onset) p.reset();
    }
    if (new_minute) {
      // The storm in progress, as it develops (a late joiner sees the storm state).
      for (std::size_t s = 0; s < Comparison::kStormStreams; ++s) {
        const std::optional<StormEvent>& open = comparison->open_storm(s);
        if (!open) continue;
        const auto& p = open_published[s];
        if (p && p->onset == open->onset && p->delta_h_nt == open->delta_h_nt &&
            p->storm_class == open->storm_class && p->minimum_time == open->minimum_time)
          continue;
        open_published[s] = open;
        publish_storm(*open);
      }
    }
  }

  void publish_sample(const CalibratedSample& s) {
    moura_CalibratedSample d{};
    d.station = text(station);
    d.time_ns = s.time;
    d.seq = s.seq;
    for (std::size_t k = 0; k < 3; ++k) {
      d.b1[k] = s.b[0][k];
      d.b2[k] = s.b[1][k];
      d.gradient[k] = s.gradient[k];
    }
    d.h1 = s.h1;
    d.f1 = s.f1;
    d.h2 = s.h2;
    d.f2 = s.f2;
    d.tmp1 = s.tmp1;
    d.tmp2 = s.tmp2;
    d.alpha_deg = s.alpha_deg;
    d.beta_deg = s.beta_deg;
    d.g = s.g;
    d.flags = s.flags;
    d.received_ns = line_received;
    if (w_sample->write(&d) == DDS_RETCODE_OK) ++counters.samples_published;
  }

  void publish_storm(const StormEvent& e) {
    ++counters.storm_updates;
    const StormRow r = storm_row(station, e);
    writer->push([r](Store& st) { return st.put_storm(r); });
    moura_StormEvent d{};
    d.station = text(station);
    d.source = text(r.source);
    d.onset_ns = r.onset;
    d.minimum_time_ns = r.minimum_time;
    d.delta_h_nt = r.delta_h_nt;
    d.storm_class = text(r.storm_class);
    d.end_ns = r.end;
    d.sudden_commencement_ns = r.sudden_commencement;
    d.sudden_commencement_nt = r.sudden_commencement_nt;
    w_storm->write(&d);
    // One line when a storm is confirmed and one when it ends; the updates in between go to debug.
    const bool first = logged_onsets.insert({e.source, e.onset}).second;
    spdlog::log(first || e.end ? spdlog::level::info : spdlog::level::debug,
                "storm {} {}: onset {} ΔH {:.1f} nT ({}){}", e.end ? "closed" : "in progress", e.source,
                format_iso8601(e.onset), e.delta_h_nt, r.storm_class,
                e.end ? fmt::format(", ended {}", format_iso8601(*e.end)) : "");
  }

  // The checkpoint: the comparison's state, where the journal and the input stand, the suppression
  // counts since the last one — one store transaction, queued after the rows produced before it.
  void checkpoint() {
    std::lock_guard l(mu);
    if (!have_frame) return;
    const Counts now = counts_of(comparison->frame_check());
    const std::int64_t day = floor_div(last_frame_time, kNsPerDay);
    std::vector<std::pair<std::size_t, std::int64_t>> delta;
    for (std::size_t j = 0; j < kCounts; ++j)
      if (now[j] > counts_at_checkpoint[j])
        delta.emplace_back(j, static_cast<std::int64_t>(now[j] - counts_at_checkpoint[j]));
    Json meta{{"version", kCheckpointVersion},
              {"fingerprint", state_fingerprint(config)},
              {"station", station},
              {"last_frame_ns", last_frame_time},
              {"last_seq", last_seq},
              {"checkpoint_key", checkpoint_key},
              {"input_lines", input_lines},
              {"journal_file", journal ? journal->position().file : ""},
              {"journal_offset", journal ? journal->position().offset : 0},
              {"counts", now},
              {"made", format_iso8601(clock.now())}};
    std::string blob = comparison->save_state();
    const std::string st = station;
    writer->push([meta = meta.dump(), blob = std::move(blob), delta, day, st](Store& s) {
      for (const auto& [j, n] : delta) {
        const auto [axis, reason] = count_name(j);
        if (const int rc = s.add_suppressions(st, day, axis, reason, n); rc != SQLITE_OK) return rc;
      }
      if (const int rc = s.put_state(kCheckpointState, blob); rc != SQLITE_OK) return rc;
      return s.put_state(kCheckpointMeta, meta);
    });
    counts_at_checkpoint = now;
    ++counters.checkpoints;
  }

  // The nightly report: when the configured time of day has passed, the report of the day that
  // ended is written on a thread of its own (from a read-only connection) and announced on DDS.
  void schedule_report() {
    ReportSettings rs;
    {
      std::lock_guard l(mu);
      rs = report_settings;
    }
    if (!rs.enabled || report_running) return;
    const TimeNs t = clock.now();
    const std::int64_t day = floor_div(t, kNsPerDay);
    const TimeNs at = TimeNs{rs.time_utc_min} * 60 * kNsPerSecond;
    const std::int64_t due = t - day * kNsPerDay >= at ? day - 1 : day - 2;  // the latest day due
    // A station's first start: its first report is of the day it started (not of days before it ran).
    if (next_report_day == INT64_MIN) next_report_day = day;
    if (next_report_day > due) return;
    const std::int64_t d = next_report_day++;
    if (report_thread.joinable()) report_thread.join();
    report_running = true;
    report_thread = std::thread([this, d, rs] {
      writer->flush(30);  // the day's rows, committed
      const std::string date = format_iso8601(d * kNsPerDay).substr(0, 10);
      std::string error;
      std::unique_ptr<Store> reader = Store::open(config.station.store.path, error, true);
      ReportOutcome r;
      if (reader) {
        ReportOptions ro;
        ro.station = station;
        ro.observatory = observatory;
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
        moura_ReportAnnouncement a{};
        a.station = text(station);
        const std::string path = fs::absolute(r.html).string();
        a.date = text(date);
        a.path = text(path);
        w_report->write(&a);
        std::lock_guard l(mu);
        ++counters.reports;
      } else {
        spdlog::log(r.bad_input ? spdlog::level::warn : spdlog::level::err, "report {}: {}", date, r.error);
      }
      writer->push([d](Store& s) { return s.put_state(kReportState, std::to_string(d)); });
      report_running = false;
    });
  }

  void housekeeping() {
    schedule_report();
    const auto now = std::chrono::steady_clock::now();
    if (now - last_health >= std::chrono::duration<double>(config.station.health_interval_s))
      publish_health();
    // Retention, once a day, counted back from the data's time or the clock's, whichever is earlier:
    // a system clock stepped years ahead, or old frames fed through a file input, must not prune
    // the store and the journal empty.
    TimeNs t;
    {
      std::lock_guard l(mu);
      if (!have_frame) return;
      t = std::min(clock.now(), last_frame_time);
    }
    const std::int64_t day = floor_div(t, kNsPerDay);
    if (day != pruned_day) {
      pruned_day = day;
      double retention_days;
      {
        std::lock_guard l(mu);
        retention_days = store_settings.retention_days;
      }
      const TimeNs before = t - static_cast<TimeNs>(retention_days * 86400e9);
      writer->push([before](Store& s) {
        s.prune(before);
        return SQLITE_OK;
      });
      if (journal) journal->prune(floor_div(before, kNsPerDay));
    }
  }

  void publish_health() {
    const auto now = std::chrono::steady_clock::now();
    const TimeNs t = clock.now();
    std::lock_guard l(mu);
    if (last_health != std::chrono::steady_clock::time_point{} && t > clock_at_health)
      frame_rate_hz = static_cast<double>(counters.frames - frames_at_health) /
                      (static_cast<double>(t - clock_at_health) * 1e-9);
    last_health = now;
    frames_at_health = counters.frames;
    clock_at_health = t;
    const FrameCheckStats& fc = comparison->frame_check();
    moura_Health h{};
    h.station = text(station);
    h.time_ns = t;
    h.uptime_s = std::chrono::duration<double>(now - started).count();
    h.frame_rate_hz = frame_rate_hz;
    for (int i = 0; i < kAxisCount; ++i)
      h.suppressed_fraction[i] =
          fc.frames > 0 ? static_cast<double>(fc.transmission_errors(i)) / static_cast<double>(fc.frames) : 0;
    h.last_reference_minute_ns = last_reference;
    h.reference_delay_s = last_reference > 0 ? static_cast<double>(t - last_reference) * 1e-9 : -1;
    h.alignment_backlog = static_cast<std::uint32_t>(comparison->held_minutes());
    const std::string store_state = writer->state();
    std::string detail;
    if (!input_error.empty()) detail += "input: " + input_error;
    if (!fetch_error.empty()) detail += std::string(detail.empty() ? "" : "; ") + "reference: " + fetch_error;
    if (const std::size_t b = writer->backlog(); b > 10000)
      detail += fmt::format("{}store backlog {}", detail.empty() ? "" : "; ", b);
    h.store_state = text(store_state);
    h.detail = text(detail);
    w_health->write(&h);
  }

  // ---------------------------------------------------------------- reference thread
  bool wait_wall(double seconds) {
    std::unique_lock l(mu);
    return !cv.wait_for(l, std::chrono::duration<double>(seconds), [&] { return stopping.load(); });
  }

  void reference_loop() {
    std::string error;
    std::unique_ptr<Store> reader = Store::open(config.station.store.path, error);
    if (!reader) {
      spdlog::error("reference: {}", error);
      return;
    }
    while (!stopping) {
      ReferenceSettings rs;
      {
        std::lock_guard l(mu);
        rs = reference_settings;
        reference_changed = false;
      }
      im::ClientConfig cc = rs;
      cc.http.cancel = &stopping;
      // Back-off delays are the server's time, not the simulation's: wall seconds.
      im::ReferenceClient client(cc, [this](double s) { wait_wall(s); });
      ReferenceSyncConfig sc;
      sc.backfill_days = rs.backfill_days;
      sc.min_refetch_interval_s = rs.poll_s;
      std::map<std::int64_t, TimeNs> handed_over;  // day → its latest minute handed to the comparison
      ReferenceSync sync(
          client, *reader, [this](StoreWriter::Work w) { writer->push(std::move(w)); }, sc);
      while (!stopping) {
        ReferenceSyncPoll p = sync.poll(clock.now());
        // A partial day is fetched whole again as it grows: only the minutes not handed over yet go
        // on (a day's minutes come in time order, so the latest one handed over marks the rest).
        std::erase_if(p.minutes, [&](const im::ReferenceMinute& m) {
          TimeNs& latest = handed_over[floor_div(m.time, kNsPerDay)];
          if (latest != 0 && m.time <= latest) return true;
          latest = m.time;
          return false;
        });
        while (handed_over.size() > 400)
          handed_over.erase(handed_over.begin());
        for (const im::ReferenceMinute& m : p.minutes) {
          moura_ReferenceMinute d{};
          d.observatory = text(observatory);
          d.time_ns = m.time;
          d.x = m.x;
          d.y = m.y;
          d.z = m.z;
          d.f = m.f;
          d.data_type = text(p.data_types[floor_div(m.time, kNsPerDay)]);
          w_reference->write(&d);
        }
        {
          std::lock_guard l(mu);
          counters.reference_minutes += p.minutes.size();
          counters.fetch_requests += static_cast<std::uint64_t>(p.requests);
          counters.fetch_failures += static_cast<std::uint64_t>(p.failures);
          if (p.failures > 0) {
            if (fetch_error != p.last_error) spdlog::warn("reference {}: {}", observatory, p.last_error);
            fetch_error = p.last_error;
          } else if (p.requests > 0) {
            fetch_error.clear();
          }
          reference_queue.insert(reference_queue.end(), p.minutes.begin(), p.minutes.end());
        }
        if (!p.minutes.empty())
          spdlog::log(p.minutes.size() >= 60 ? spdlog::level::info : spdlog::level::debug,
                      "reference {}: {} new minute(s) from {} request(s)", observatory, p.minutes.size(),
                      p.requests);
        if (!wait_wall(clock.wall_seconds(rs.poll_s))) break;
        std::lock_guard l(mu);
        if (reference_changed) break;  // rebuilt with the new settings
      }
    }
  }
};

Service::Service() : impl_(std::make_unique<Impl>()) {}

Service::~Service() {
  stop();
}

std::unique_ptr<Service> Service::create(ServiceOptions options, std::string& error) {
  std::unique_ptr<Service> svc(new Service);
  Impl& s = *svc->impl_;
  s.o = std::move(options);
  s.config = s.o.config;
  const Config& c = s.config;
  s.station = c.station.name;
  s.observatory = c.station.reference.observatory;
  s.reference_settings = c.station.reference;
  s.store_settings = c.station.store;
  s.report_settings = c.station.report;

  // The store, and what the last run left there.
  std::error_code ec;
  const fs::path db = c.station.store.path;
  if (db.has_parent_path()) fs::create_directories(db.parent_path(), ec);
  std::unique_ptr<Store> store = Store::open(c.station.store.path, error);
  if (!store) return nullptr;
  std::optional<Json> meta;
  std::optional<std::string> blob;
  if (auto m = store->state(kCheckpointMeta)) {
    meta = Json::parse(*m, nullptr, false);
    if (meta->is_discarded() || !meta->is_object()) meta.reset();
    blob = store->state(kCheckpointState);
  }

  ComparisonOutputs outputs{
      .samples = true, .minutes = true, .comparisons = true, .offset_drift = true, .storms = true};
  s.comparison = std::make_unique<Comparison>(c.instrument, c.comparison, s.observatory, outputs);
  if (meta && blob) {
    const std::string fp = meta->value("fingerprint", "");
    std::string why;
    if (meta->value("version", 0) != kCheckpointVersion) {
      spdlog::warn("checkpoint: version {} is not this program's ({}); the estimators start afresh",
                   meta->value("version", 0), kCheckpointVersion);
    } else if (fp != state_fingerprint(c)) {
      spdlog::warn(
          "checkpoint: made under another calibration or [comparison] (fingerprint {} → {}); the "
          "estimators start afresh",
          fp, state_fingerprint(c));
    } else if (!s.comparison->restore_state(*blob, why)) {
      spdlog::error("checkpoint: cannot be restored ({}); the estimators start afresh", why);
      s.comparison = std::make_unique<Comparison>(c.instrument, c.comparison, s.observatory, outputs);
    } else {
      s.counters.restored = true;
      s.last_frame_time = meta->value("last_frame_ns", TimeNs{0});
      s.last_seq = meta->value("last_seq", std::uint32_t{0});
      s.have_frame = true;
      s.last_day = floor_div(s.last_frame_time, kNsPerDay);
      s.checkpoint_key = meta->value("checkpoint_key", INT64_MIN);
      s.input_lines = meta->value("input_lines", std::uint64_t{0});
      const auto counts = meta->value("counts", std::vector<std::uint64_t>{});
      for (std::size_t j = 0; j < std::min(counts.size(), kCounts); ++j)
        s.counts_at_checkpoint[j] = counts[j];
      s.replay_from =
          RawJournal::Position{meta->value("journal_file", ""), meta->value("journal_offset", 0LL)};
      spdlog::info("checkpoint: restored (last frame {}, made {})", format_iso8601(s.last_frame_time),
                   meta->value("made", ""));
      // The reference minutes the comparison may still be waiting for.
      const TimeNs from = s.last_frame_time - static_cast<TimeNs>((c.comparison.horizon_s + 86400) * 1e9);
      s.stored_reference = store->reference_minutes(s.observatory, from, INT64_MAX);
    }
  }
  if (auto d = store->state(kReportState)) s.next_report_day = std::stoll(*d) + 1;
  s.writer = std::make_unique<StoreWriter>(std::move(store));

  if (!c.station.store.raw_dir.empty()) {
    s.journal = RawJournal::open(c.station.store.raw_dir, s.station, error);
    if (!s.journal) return nullptr;
  } else if (s.replay_from) {
    spdlog::warn("checkpoint: no raw journal ([store] raw_dir is empty): frames after it are lost");
    s.replay_from.reset();
  }
  if (s.replay_from && s.replay_from->file.empty()) s.replay_from->offset = 0;

  // DDS.
  s.participant = dds::Participant::create(c.station.dds, error);
  if (!s.participant) return nullptr;
  const auto make = [&](const char* name, std::unique_ptr<dds::Writer>& w, int history = 0) {
    w = std::make_unique<dds::Writer>(*s.participant, *dds::find_topic(name), error, history);
    return w->ok();
  };
  // A keep-last writer never blocks the station; a subscriber silent for longer than this loses the oldest.
  const int sample_history = dds::sample_history(c);
  spdlog::info("DDS: CalibratedSample history {} sample(s) ([dds] sample_history_s {})", sample_history,
               c.station.dds.sample_history_s);
  if (!make("CalibratedSample", s.w_sample, sample_history) || !make("MinuteSample", s.w_minute) ||
      !make("ReferenceMinute", s.w_reference) || !make("Comparison", s.w_comparison) ||
      !make("OffsetDriftEstimate", s.w_estimate) || !make("StormEvent", s.w_storm) ||
      !make("Health", s.w_health) || !make("ReportAnnouncement", s.w_report))
    return nullptr;

  // The input. The simulator resumes after the last frame it made; file inputs after the lines
  // already taken.
  const InputSettings& in = c.station.input;
  if (in.kind == InputKind::simulator) {
    const double step_s = 1 / c.simulator.rate_hz;
    TimeNs first;
    std::uint32_t next_seq = s.have_frame ? s.last_seq + 1 : 0;
    if (s.have_frame)
      first = s.last_frame_time + static_cast<TimeNs>(std::llround(step_s * 1e9));
    else if (in.start)
      first = *in.start;
    else
      first = ServiceClock().now();
    if (s.journal && s.replay_from) {
      // Frames journaled after the checkpoint come back in the replay: the simulator goes on after them.
      std::string why;
      TimeNs last = 0;
      s.journal->replay(
          *s.replay_from,
          [&](std::string_view line) {
            RawFrame f;
            if (!parse_raw_frame(line, f) && f.time > last) {
              last = f.time;
              next_seq = f.seq + 1;
            }
          },
          why);
      if (last > 0) first = last + static_cast<TimeNs>(std::llround(step_s * 1e9));
    }
    s.clock = in.speed == 1 && !in.start ? ServiceClock() : ServiceClock(first, in.speed);
    s.source = std::make_unique<SimulatorSource>(s.o.simulator_truth.value_or(c.instrument), c.simulator,
                                                 first, s.clock, next_seq);
  } else {
    s.source = open_input(in, error);
    if (!s.source) return nullptr;
    s.file_input = in.kind == InputKind::file || in.kind == InputKind::follow;
    if (s.file_input) s.skip_input_lines = s.input_lines;
    s.input_lines = 0;
  }
  return svc;
}

void Service::start() {
  Impl& s = *impl_;
  spdlog::info("serving station {} (input {}, reference {} at {}, store {})", s.station, s.source->name(),
               s.observatory, s.config.station.reference.base_url, s.config.station.store.path);
  s.fusion_thread = std::thread([&s] { s.fusion_loop(); });
  s.reference_thread = std::thread([&s] { s.reference_loop(); });
}

bool Service::finished() const {
  return impl_->done;
}

void Service::stop(double flush_s) {
  Impl& s = *impl_;
  if (s.stopped) return;
  s.stopped = true;
  {
    std::lock_guard l(s.mu);
    s.stopping = true;
  }
  s.cv.notify_all();
  if (s.fusion_thread.joinable()) s.fusion_thread.join();
  if (s.reference_thread.joinable()) s.reference_thread.join();
  if (s.report_thread.joinable()) s.report_thread.join();
  if (s.writer && !s.writer->flush(flush_s))
    spdlog::error("store: {} write(s) not committed at stop ({})", s.writer->backlog(), s.writer->state());
  s.writer.reset();
}

std::vector<std::string> Service::reload(const Config& next) {
  Impl& s = *impl_;
  std::vector<std::string> out;
  std::lock_guard l(s.mu);
  const StationConfig& a = s.config.station;
  const StationConfig& b = next.station;
  if (!(s.reference_settings == b.reference)) {
    s.reference_settings = b.reference;
    s.reference_changed = true;
    out.push_back("[reference] changed: the client starts again with the new settings");
  }
  if (s.store_settings.retention_days != b.store.retention_days ||
      s.store_settings.frame_samples != b.store.frame_samples) {
    s.store_settings.retention_days = b.store.retention_days;
    s.store_settings.frame_samples = b.store.frame_samples;
    out.push_back("[store] retention_days and frame_samples applied");
  }
  if (!(s.report_settings == b.report)) {
    s.report_settings = b.report;
    out.push_back("[report] applied");
  }
  const auto needs_restart = [&](bool changed, const char* what) {
    if (changed) out.push_back(fmt::format("{} changed: needs a restart (kept as it was)", what));
  };
  needs_restart(state_fingerprint(s.config) != state_fingerprint(next), "the calibration or [comparison]");
  needs_restart(!(a.dds == b.dds), "[dds]");
  needs_restart(!(a.input == b.input) || !(s.config.simulator == next.simulator), "[input] or [simulator]");
  needs_restart(a.store.path != b.store.path || a.store.raw_dir != b.store.raw_dir ||
                    a.store.checkpoint_s != b.store.checkpoint_s,
                "[store] path, raw_dir or checkpoint_s");
  s.cv.notify_all();
  return out;
}

bool Service::alive(std::chrono::milliseconds within) const {
  const auto now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::steady_clock::now().time_since_epoch())
                       .count();
  return impl_->done || now - impl_->heartbeat_ns.load() < std::chrono::nanoseconds(within).count();
}

ServiceCounters Service::counters() const {
  std::lock_guard l(impl_->mu);
  return impl_->counters;
}

const ServiceClock& Service::clock() const {
  return impl_->clock;
}

std::string Service::status_line() const {
  const ServiceCounters c = counters();
  return fmt::format("{} frames, {} minutes, {} reference minutes, {} estimates", c.frames, c.minutes,
                     c.reference_minutes, c.estimates);
}

}  // namespace moura
