#include "service/service.hpp"

#include <sys/stat.h>
#include <sys/statvfs.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "fusion/comparison.hpp"
#include "fusion/raw_frame.hpp"
#include "intermagnet/reference_client.hpp"
#include "service/checkpoint.hpp"
#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/dds/samples.hpp"
#include "service/hapi_server.hpp"
#include "service/heap.hpp"
#include "service/input.hpp"
#include "service/journal.hpp"
#include "service/reference_files.hpp"
#include "service/reference_poller.hpp"
#include "service/report_scheduler.hpp"
#include "service/rows.hpp"
#include "service/sim_source.hpp"
#include "service/store.hpp"

namespace moura {

namespace fs = std::filesystem;
namespace im = intermagnet;

namespace {

// `resume`: where a file input stood at the checkpoint.
std::unique_ptr<input::LineSource> open_input(const InputSettings& in,
                                              const std::optional<input::FilePosition>& resume,
                                              std::string& error) {
  switch (in.kind) {
    case InputKind::file:
      return input::open_file(in.path, resume);
    case InputKind::follow:
      return input::follow_file(in.path, true, resume);
    case InputKind::tcp:
      return input::tcp_client(in.host, in.port, in.tcp);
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

// The store, its folder made when there is none.
std::unique_ptr<Store> open_store(const std::string& path, std::string& error) {
  std::error_code ec;
  const fs::path db = path;
  if (db.has_parent_path()) fs::create_directories(db.parent_path(), ec);
  return Store::open(path, error);
}

// Health's frame rate: the frames counted between two Health samples, over the service clock's time
// between them.
struct FrameRate {
  std::chrono::steady_clock::time_point last{};  // when the last Health sample went out
  std::uint64_t frames = 0;
  TimeNs clock = 0;
  double hz = 0;

  double update(std::chrono::steady_clock::time_point now, std::uint64_t frames_now, TimeNs t) {
    if (last != std::chrono::steady_clock::time_point{} && t > clock)
      hz = static_cast<double>(frames_now - frames) / (static_cast<double>(t - clock) * 1e-9);
    last = now;
    frames = frames_now;
    clock = t;
    return hz;
  }
};

// What a restart takes up again before the input's next line.
struct Replay {
  std::optional<RawJournal::Position> from;  // the journal's lines after the checkpoint
  std::vector<ReferenceRow> stored_reference;
  bool file_input = false;
  // File inputs resume where they stood at the checkpoint (StreamPosition::input); the journal's
  // lines after it, replayed, are the ones the input gives first, and are passed over
  // (StreamPosition::input_after), the last of them checked against the journal's last.
  std::string last_replayed;
  // A checkpoint of an earlier build has no position: the input is read from its start and this many
  // of all its lines are passed over.
  std::uint64_t skip_input_lines = 0;
  bool skip_every_line = false;
};

// The storms published: the open one of each stream as last sent (an update goes out only when it
// changed), and the storms already logged (one info line when confirmed, one when closed).
struct PublishedStorms {
  std::array<std::optional<StormEvent>, Comparison::kStormStreams> open;
  std::set<std::pair<std::string, TimeNs>> logged;
};

// The K index published: the minutes each stream's K index had when its provisional K last went out.
struct PublishedKIndex {
  std::array<std::uint64_t, Comparison::kStormStreams> minutes{};
};

// The live K index from [activity] (docs/activity.md, "Live"): on with k9_nt and longitude_deg; the
// reference's K9 its own key, else the station's. Not in the state fingerprint: a checkpoint of other
// settings restarts the K streams only (Comparison::kindex_restarted()).
ComparisonKIndex kindex_settings(const ActivitySettings& a) {
  ComparisonKIndex k;
  if (!a.k9_nt || !a.longitude_deg) return k;
  k.enabled = true;
  k.k9_nt = *a.k9_nt;
  k.reference_k9_nt = a.reference_k9_nt.value_or(*a.k9_nt);
  k.longitude_deg = *a.longitude_deg;
  return k;
}

}  // namespace

std::string state_fingerprint(const Config& config) {
  // The effective TOML of a default configuration with only these set: the value of earlier versions,
  // so that a station upgraded in place keeps its checkpoint.
  Config c;
  c.instrument = config.instrument;
  c.comparison = config.comparison;
  c.station.name = config.station.name;
  c.station.reference.observatory = config.station.reference.observatory;
  // Keys added since leave it as it was: they do not touch the state.
  static const std::vector<std::string> kNewer{"store.raw_retention_days", "store.min_free_mb",
                                               "input.connect_timeout_s",  "input.idle_timeout_s",
                                               "input.keepalive_idle_s",   "input.keepalive_interval_s",
                                               "input.keepalive_count",    "input.user_timeout_s"};
  return fmt::format("{:08x}", crc32_of(to_toml(c, kNewer)));
}

struct Service::Impl {
  Config config;  // as started; the reloadable parts are in the settings below and the poller's
  std::string station, observatory;
  ServiceClock clock;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  // The adapters, and the units with threads of their own.
  std::unique_ptr<StoreWriter> writer;
  std::unique_ptr<RawJournal> journal;
  std::unique_ptr<dds::Publisher> dds;
  std::unique_ptr<input::LineSource> source;
  std::unique_ptr<ReferencePoller> reference;
  std::unique_ptr<ReportScheduler> report;
  std::unique_ptr<HapiServer> hapi;  // [hapi] enabled: the HAPI server over the store (docs/hapi.md)

  // Fusion thread state.
  std::unique_ptr<Comparison> comparison;
  std::unique_ptr<Checkpoints> checkpoints;
  StreamPosition at;
  Replay replay;
  // While the journal is replayed: where the line being processed starts (a checkpoint then resumes
  // there, not at the journal's end).
  std::optional<RawJournal::Position> replay_at;
  TimeNs line_received = 0;            // host UTC when the line being handled was taken from the input
  std::vector<SampleRow> sample_rows;  // published, not yet handed to the store
  PublishedStorms storms;
  PublishedKIndex kindex;
  std::optional<JointFitEstimate> joint_estimate;  // the latest, for the drift estimates' σs
  std::int64_t pruned_day = INT64_MIN;
  FrameRate health_rate;
  int disk_level = 0;     // free space: 0 fine, 1 below twice [store] min_free_mb, 2 below it
  std::string disk_note;  // for Health (under mu)

  // Which checkpoint the store holds, for the journal's retention (its replay's first file is kept):
  // the one restored, then each one the writer committed (under checkpoint_mu).
  std::mutex checkpoint_mu;
  std::optional<std::string> checkpoint_ran;  // in the batch being committed
  bool checkpoint_stored = false;
  std::string checkpoint_file;

  // Shared with other threads.
  mutable std::mutex mu;
  std::condition_variable cv;
  std::atomic<bool> stopping{false};
  std::atomic<bool> done{false};
  std::atomic<bool> ready{false};  // the journal's replay is over: the service runs live
  std::atomic<std::int64_t> heartbeat_ns{0};
  StoreSettings store_settings;  // retention and frame_samples are reloadable
  ReportSettings report_settings;
  ExportSettings export_settings;  // [export], reloadable as [report]
  std::string input_error;
  TimeNs last_reference = 0;
  ServiceCounters counters;  // the reference's and the reports' are their units'

  std::thread fusion_thread;
  bool stopped = false;

  // Reprocessing (ServiceOptions::reprocess): the settings, the reference's day files, the day loaded
  // and its minutes not handed over yet, and what the run did.
  struct Reprocess {
    ReprocessSettings settings;
    std::unique_ptr<ReferenceFiles> files;
    TimeNs fed_through = INT64_MIN;  // the data's time: minutes up to it were handed to the comparison
    std::int64_t loaded_day = INT64_MIN;
    ReferenceFiles::Day day;
    std::size_t next = 0;  // in day.minutes
    bool reports_started = false;
    ReprocessSummary summary;
  };
  std::optional<Reprocess> reprocessing;

  void beat() {
    heartbeat_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::steady_clock::now().time_since_epoch())
                       .count();
  }

  // ---------------------------------------------------------------- start
  void configure(const Config& c) {
    config = c;
    station = c.station.name;
    observatory = c.station.reference.observatory;
    store_settings = c.station.store;
    report_settings = c.station.report;
    export_settings = c.station.export_;
  }

  // What the last run left in the store: the comparison from its checkpoint, where the stream stood,
  // what to take up again.
  void restore(Store& store) {
    checkpoints = std::make_unique<Checkpoints>(station, state_fingerprint(config));
    Checkpoints::Restored r = checkpoints->restore(store, observatory, config.comparison.horizon_s, [&] {
      ComparisonOutputs outputs{.samples = true,
                                .minutes = true,
                                .comparisons = true,
                                .offset_drift = true,
                                .storms = true,
                                .joint_fit = true,
                                .joint_fit_estimates = true};
      return std::make_unique<Comparison>(config.instrument, config.comparison, observatory, outputs,
                                          kindex_settings(config.station.activity));
    });
    comparison = std::move(r.comparison);
    // The hourly joint fit runs on this (the fusion) thread: a long one (a 14-day window slow to
    // converge) beats the watchdog at every Gauss–Newton step instead of going silent past WatchdogSec.
    comparison->set_fit_progress([this] { beat(); });
    const ComparisonKIndex& k = comparison->kindex_config();
    if (k.enabled)
      spdlog::info("K index: live, K9 {:g} nT (reference {:g} nT), longitude {:g}°", k.k9_nt,
                   k.reference_k9_nt, k.longitude_deg);
    else if (config.station.activity.k9_nt)
      spdlog::info("K index: not live ([activity] longitude_deg is not set)");
    if (!r.restored) return;
    if (comparison->kindex_restarted())
      spdlog::warn("checkpoint: made with other [activity] K index settings; the K streams start afresh");
    counters.restored = true;
    at = r.position;
    replay.from = std::move(r.journal);
    if (replay.from) {
      checkpoint_stored = true;
      checkpoint_file = replay.from->file;
    }
    replay.stored_reference = std::move(r.reference);
  }

  bool open_journal(std::string& error) {
    const StoreSettings& st = config.station.store;
    if (!st.raw_dir.empty()) {
      journal = RawJournal::open(st.raw_dir, station, error);
      if (!journal) return false;
      if (!journal->repaired().empty()) spdlog::warn("raw journal: {}", journal->repaired());
      // Nothing is committed before the journal's lines it was made from are durable.
      writer->before_commit([j = journal.get(), last = std::string()]() mutable {
        std::string why;
        if (j->sync(why)) {
          last.clear();
        } else if (why != last) {
          spdlog::error("raw journal: {}; stored rows may outrun it after a power cut", why);
          last = why;
        }
      });
      writer->after_commit([this] {
        std::lock_guard l(checkpoint_mu);
        if (!checkpoint_ran) return;
        checkpoint_stored = true;
        checkpoint_file = *checkpoint_ran;
        checkpoint_ran.reset();
      });
      // A checkpoint of an older build, which did not sync, can point past what a power cut left.
      if (replay.from && !replay.from->file.empty()) {
        const std::int64_t size = journal->file_size(replay.from->file);
        if (size >= 0 && replay.from->offset > size) {
          spdlog::warn("checkpoint: points past the end of {} ({} > {} bytes): replayed from its end",
                       replay.from->file, replay.from->offset, size);
          replay.from->offset = size;
        }
      }
    } else if (replay.from) {
      spdlog::warn("checkpoint: no raw journal ([store] raw_dir is empty): frames after it are lost");
      replay.from.reset();
    }
    if (replay.from && replay.from->file.empty()) replay.from->offset = 0;
    return true;
  }

  bool open_dds(std::string& error) {
    // A keep-last writer never blocks the station; a subscriber silent for longer than this loses the oldest.
    const int sample_history = dds::sample_history(config);
    dds = dds::Publisher::create(config.station.dds, sample_history, error);
    if (!dds) return false;
    spdlog::info("DDS: CalibratedSample history {} sample(s) ([dds] sample_history_s {})", sample_history,
                 config.station.dds.sample_history_s);
    if (const auto exposed = dds_exposure_warning(config)) spdlog::warn("DDS: {}", exposed->substr(9));
    if (!dds->rotation_error().empty())
      spdlog::warn("DDS: no RotationEstimate writer ({}): rotation estimates go to the store only",
                   dds->rotation_error());
    if (!dds->kindex_error().empty())
      spdlog::warn("DDS: no KIndexSample writer ({}): the K index goes to the store only",
                   dds->kindex_error());
    return true;
  }

  // The input. The simulator resumes after the last frame it made; file inputs after the lines
  // already taken.
  bool open_source(const std::optional<InstrumentConfig>& simulator_truth, std::string& error) {
    const InputSettings& in = config.station.input;
    if (in.kind == InputKind::simulator) {
      open_simulator(simulator_truth.value_or(config.instrument));
      return true;
    }
    replay.file_input = in.kind == InputKind::file || in.kind == InputKind::follow;
    const bool restored = counters.restored && replay.file_input;
    source = open_input(in, restored ? at.input : std::nullopt, error);
    if (!source) return false;
    if (!source->resumed().empty()) spdlog::info("input {}: {}", source->name(), source->resumed());
    if (restored && !at.input) {
      replay.skip_every_line = true;
      replay.skip_input_lines = at.input_lines;
    }
    // Read from the start of a file other than the one of the checkpoint: nothing is passed over (the
    // lines replayed from the journal may come again: dropped and counted as repeats, never lost).
    if (restored && at.input && !source->resumed_at_position()) {
      replay.file_input = false;
      at.input = source->position();
    }
    if (!replay.file_input || replay.skip_every_line) at.input_after = 0;
    at.input_lines = 0;
    return true;
  }

  void open_simulator(const InstrumentConfig& truth) {
    const InputSettings& in = config.station.input;
    const auto step = static_cast<TimeNs>(std::llround(1 / config.simulator.rate_hz * 1e9));
    TimeNs first;
    std::uint32_t next_seq = at.have_frame ? at.last_seq + 1 : 0;
    if (at.have_frame)
      first = at.last_frame_time + step;
    else if (in.start)
      first = *in.start;
    else
      first = ServiceClock().now();
    // Frames journaled after the checkpoint come back in the replay: the simulator goes on after them.
    if (journal && replay.from) {
      if (const std::optional<JournaledFrame> last = last_journaled_frame(*journal, *replay.from)) {
        first = last->time + step;
        next_seq = last->seq + 1;
      }
    }
    clock = in.speed == 1 && !in.start ? ServiceClock() : ServiceClock(first, in.speed);
    source = std::make_unique<SimulatorSource>(truth, config.simulator, first, clock, next_seq);
  }

  // The units that run threads of their own, on the store writer, DDS and the clock made above.
  void make_units(std::int64_t next_report_day) {
    if (!reprocessing)
      reference = std::make_unique<ReferencePoller>(config.station.store.path, observatory,
                                                    config.station.reference, clock, *writer, *dds);
    report = std::make_unique<ReportScheduler>(config.station.store.path, station, observatory,
                                               next_report_day, clock, *writer, *dds);
  }

  // ---------------------------------------------------------------- fusion thread
  void fusion_loop() {
    beat();
    resume();
    ready = true;
    std::string line;
    bool ended = false;
    while (!stopping) {
      beat();
      drain_references();
      const input::Status st = source->next(line, 0.05);
      if (st == input::Status::end) {
        ended = true;
        break;
      }
      if (st == input::Status::line)
        take_lines(line);
      else if (st == input::Status::error)
        input_failed();
      housekeeping();
    }
    // The end: what arrived from the reference meanwhile, then a checkpoint of where we are.
    drain_references();
    checkpoint();
    publish_health();
    if (ended) spdlog::info("input {} ended after {} line(s)", source->name(), at.input_lines);
    if (journal && journal->held() > 0)
      spdlog::error("raw journal: {} line(s) held in memory (the disk refused them: {}) are lost at the stop",
                    journal->held(), journal->error());
    done = true;
    cv.notify_all();
  }

  // After a restart: the stored reference minutes the comparison may wait for, then the journal's
  // lines after the checkpoint.
  void resume() {
    if (!replay.stored_reference.empty()) {
      for (const ReferenceRow& r : replay.stored_reference)
        comparison->push_reference(r.time, r.x, r.y, r.z, r.f);
      last_reference = replay.stored_reference.back().time;
      replay.stored_reference.clear();
      drain_outputs(true);
    }
    if (!replay.from || !journal) return;
    // The fusion thread beats on through a long replay (the watchdog), checkpoints in it as it would
    // live, and stops in it when asked to.
    std::string error;
    spdlog::info("replay: the raw journal from {} at {}", replay.from->file, replay.from->offset);
    const std::int64_t n = journal->replay(
        *replay.from,
        [&](std::string_view line, const RawJournal::Position& where) {
          replay_at = where;
          if (stopping) return false;
          beat();
          handle_line(line, true);
          // A file input gives these lines again after the replay: counted, so that they are passed
          // over (a checkpoint in the replay keeps the count so far: its replay starts after them).
          if (replay.file_input && !replay.skip_every_line) {
            ++at.input_after;
            replay.last_replayed = line;
          }
          return true;
        },
        error);
    if (n < 0) {
      spdlog::error("replay: {}", error);
    } else if (stopping) {
      spdlog::info("replay: stopped after {} line(s); the checkpoint resumes at {} {}", n, replay_at->file,
                   replay_at->offset);
      return;
    } else {
      spdlog::info("replay: {} line(s) received after the checkpoint processed again", n);
    }
    replay_at.reset();
    std::lock_guard l(mu);
    counters.replayed_lines = n > 0 ? static_cast<std::uint64_t>(n) : 0;
    // A file input gives those lines again: they are passed over. A live source (and the
    // simulator, which resumes after the last frame) does not.
    if (replay.skip_every_line) replay.skip_input_lines += counters.replayed_lines;
  }

  // A line, then what else is there at once, without the housekeeping between lines.
  void take_lines(std::string& line) {
    line_received = host_utc_ns();
    input_recovered();
    take_line(line);
    for (int k = 0; k < 255 && !stopping; ++k) {
      if (source->next(line, 0) != input::Status::line) break;
      line_received = host_utc_ns();
      take_line(line);
    }
  }

  // A file input passes over the lines it had given before the restart; its position, after the line.
  void take_line(const std::string& line) {
    if (replay.skip_input_lines > 0 || at.input_after > 0) {
      if (replay.skip_input_lines > 0) {
        --replay.skip_input_lines;
      } else if (!line.empty() && line.rfind("time_utc,", 0) != 0 && --at.input_after == 0 &&
                 !replay.last_replayed.empty() && line != replay.last_replayed) {
        spdlog::warn(
            "input {}: the line where the journal's replay ends is not its last one; lines may be "
            "taken twice or missed",
            source->name());
      }
      ++at.input_lines;
      at.input = source->position();
      return;
    }
    handle_line(line, false);
    at.input = source->position();
  }

  void input_failed() {
    std::lock_guard l(mu);
    if (input_error != source->error()) spdlog::warn("input {}: {}", source->name(), source->error());
    input_error = source->error();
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
    if (line.empty() || line.rfind("time_utc,", 0) == 0) {  // a header (a file input's first line)
      ++at.input_lines;
      return;
    }
    RawFrame f;
    const std::optional<FrameError> e = parse_raw_frame(line, f);
    if (!e) {
      // The checkpoint of a period is taken before its first frame is processed, at the journal's
      // position before that frame's line: a replay starts exactly there.
      const std::int64_t key =
          floor_div(f.time, static_cast<std::int64_t>(store_settings.checkpoint_s * 1e9));
      if (at.have_frame && key != at.checkpoint_key) checkpoint();
      at.checkpoint_key = key;
      at.last_day = floor_div(f.time, kNsPerDay);
      // Reprocessing stops before a frame it cannot give its reference or report (the last checkpoint
      // stays before it).
      if (reprocessing && !data_time_passes(f.time)) return;
    }
    // Counted after the checkpoint, which stands before this line (a restart from it takes it again).
    ++at.input_lines;
    std::unique_lock l(mu);
    ++counters.lines;
    if (replaying) ++counters.replayed_lines;
    if (e) {
      ++counters.bad_lines;
      comparison->reject_line(e->crc);
    } else {
      ++counters.frames;
      comparison->push_frame(f);
      at.last_frame_time = f.time;
      at.last_seq = f.seq;
      at.have_frame = true;
    }
    // The frame's CalibratedSample goes out at once; then the line goes into the raw journal, and
    // only then is anything made from it handed to the store. A crash in between loses what is in
    // memory only, which the checkpoint and the journal make again, and at most this one sample's
    // line, which a crash just before the read would have lost as well.
    publish_samples_locked(replaying);
    if (!replaying && journal) {
      l.unlock();
      const bool written = journal->append(line, at.last_day);
      l.lock();
      if (!written) {
        if (input_error != journal->error()) spdlog::error("raw journal: {}", journal->error());
        input_error = journal->error();
      }
    }
    drain_outputs_locked(replaying);
  }

  void drain_references() {
    if (!reference) return;
    const std::vector<im::ReferenceMinute> q = reference->take();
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
      if (!replaying && dds->write(dds::calibrated_sample(station, *s, line_received)))
        ++counters.samples_published;
      if (store_settings.frame_samples)
        sample_rows.push_back({station, s->time, s->seq, s->b[0], s->b[1], s->flags});
    }
  }

  // Every output of the comparison: its row to the store, its sample to DDS.
  void drain_outputs_locked(bool replaying) {
    publish_samples_locked(replaying);
    for (SampleRow& r : sample_rows)
      writer->push(store_work(std::move(r)));
    sample_rows.clear();
    bool new_minute = false;
    while (auto m = comparison->pop_minute()) {
      new_minute = true;
      ++counters.minutes;
      const MinuteRow r = minute_row(station, *m);
      writer->push(store_work(r));
      dds->write(dds::minute_sample(r));
    }
    while (auto c = comparison->pop_comparison()) {
      ++counters.comparisons;
      const ComparisonRow r = comparison_row(station, *c);
      writer->push(store_work(r));
      dds->write(dds::comparison_sample(r, config.comparison.clock_offset_s));
    }
    // The joint fit's estimate comes out just before the same block's offset-drift ones (at most hourly):
    // its rotations go out now, its axes with the drift estimates that follow.
    while (auto j = comparison->pop_joint_fit()) {
      for (const SensorRotationEstimate& rot : j->rotation) {
        const RotationRow r = rotation_row(station, j->time, rot);
        writer->push(store_work(r));
        dds->write(dds::rotation_sample(r));
      }
      joint_estimate = std::move(*j);
    }
    while (auto e = comparison->pop_offset_drift()) {
      ++counters.estimates;
      const JointFitAxisEstimate* joint = nullptr;
      if (joint_estimate)
        for (const JointFitAxisEstimate& a : joint_estimate->axes)
          if (a.axis == e->axis) joint = &a;
      const EstimateRow r = estimate_row(station, *e, joint);
      writer->push(store_work(r));
      dds->write(dds::estimate_sample(r));
    }
    drain_storms_locked(new_minute);
    drain_kindex_locked(replaying);
  }

  // The K index: each final as its interval ends; the running interval's provisional K after each new
  // minute of its stream (live only: a replay publishes its finals, and the first live minute the
  // provisional). Both to the store (a final replaces its interval's provisional row) and to DDS.
  void drain_kindex_locked(bool replaying) {
    while (auto k = comparison->pop_kindex())
      publish_kindex(kindex_row(station, k->source, k->k9_nt, k->interval));
    if (replaying || !comparison->kindex_config().enabled) return;
    for (std::size_t s = 0; s < Comparison::kStormStreams; ++s) {
      const std::uint64_t n = comparison->kindex_minutes(s);
      if (n == kindex.minutes[s]) continue;
      kindex.minutes[s] = n;
      if (const std::optional<KInterval> p = comparison->kindex_provisional(s))
        publish_kindex(kindex_row(station, comparison->storm_source(s), comparison->kindex_k9_nt(s), *p));
    }
  }

  void publish_kindex(const KIndexRow& r) {
    writer->push(store_work(r));
    dds->write(dds::kindex_sample(r));
    if (!r.provisional)
      spdlog::debug("K index {} {}: K{} ({:.1f} nT)", r.source, format_iso8601(r.start), r.k, r.range_nt);
  }

  void drain_storms_locked(bool new_minute) {
    while (auto e = comparison->pop_storm()) {
      publish_storm(*e);
      for (auto& p : storms.open)
        if (p && p->source == e->source && p->onset == e->onset) p.reset();
    }
    if (!new_minute) return;
    // The storm in progress, as it develops (a late joiner sees the storm state).
    for (std::size_t s = 0; s < Comparison::kStormStreams; ++s) {
      const std::optional<StormEvent>& open = comparison->open_storm(s);
      if (!open) continue;
      const auto& p = storms.open[s];
      if (p && p->onset == open->onset && p->delta_h_nt == open->delta_h_nt &&
          p->storm_class == open->storm_class && p->minimum_time == open->minimum_time)
        continue;
      storms.open[s] = open;
      publish_storm(*open);
    }
  }

  void publish_storm(const StormEvent& e) {
    ++counters.storm_updates;
    const StormRow r = storm_row(station, e);
    writer->push(store_work(r));
    dds->write(dds::storm_sample(r));
    // One line when a storm is confirmed and one when it ends; the updates in between go to debug.
    const bool first = storms.logged.insert({e.source, e.onset}).second;
    spdlog::log(first || e.end ? spdlog::level::info : spdlog::level::debug,
                "storm {} {}: onset {} ΔH {:.1f} nT (Dst-equivalent {:.1f}, {}){}",
                e.end ? "closed" : "in progress", e.source, format_iso8601(e.onset), e.delta_h_nt,
                e.delta_h_scaled_nt, r.storm_class,
                e.end ? fmt::format(", ended {}", format_iso8601(*e.end)) : "");
  }

  // The checkpoint (service/checkpoint.hpp), queued after the rows produced before it.
  // In a replay it is at the line being replayed, and counts the input's lines a file input passes
  // over up to it. The store's writer syncs the journal before the commit (open_journal).
  void checkpoint() {
    std::lock_guard l(mu);
    if (!at.have_frame) return;
    // Lines a full disk holds in the journal's memory come after its position: a checkpoint now
    // would replay them twice once they are written. The next one after they are is taken.
    if (!replay_at && journal && journal->held() > 0) return;
    StreamPosition p = at;
    RawJournal::Position position;
    if (replay_at) {
      position = *replay_at;
      if (replay.file_input) p.input_lines += replay.skip_input_lines;
    } else if (journal) {
      position = journal->position();
    }
    StoreWriter::CheckpointWork w = checkpoints->take(*comparison, p, position, clock.now());
    w.state = [this, state = std::move(w.state), file = position.file](Store& s) {
      const int rc = state(s);
      if (rc == 0) {  // SQLITE_OK: stored once the batch commits (after_commit)
        std::lock_guard cl(checkpoint_mu);
        checkpoint_ran = file;
      }
      return rc;
    };
    writer->push_checkpoint(std::move(w));
    ++counters.checkpoints;
  }

  // ---------------------------------------------------------------- reprocessing
  // The store's checkpoint (refused when it is not this configuration's: a reprocessing goes into a new
  // store), the journal to read, where the run starts and whether it may.
  bool open_reprocess(Store& store, const ReprocessSettings& settings, std::string& error) {
    reprocessing.emplace();
    Reprocess& rp = *reprocessing;
    rp.settings = settings;
    ReprocessSummary& sum = rp.summary;
    const std::string& path = config.station.store.path;
    const bool had_checkpoint = Checkpoints::present(store);
    std::string why;
    const std::optional<StoreSubjects> subjects = store.subjects(why);
    if (!subjects) {
      error = fmt::format("{}: {}", path, why);
      return false;
    }
    restore(store);
    if (!counters.restored && had_checkpoint) {
      error = fmt::format(
          "{}: its checkpoint was not made under this configuration and version (the warning above "
          "says why): reprocess into a new store",
          path);
      return false;
    }
    if (!counters.restored && (!subjects->stations.empty() || !subjects->observatories.empty())) {
      error = fmt::format(
          "{}: holds rows but no checkpoint (not a store that moura reprocess made): reprocess into "
          "a new store",
          path);
      return false;
    }
    if (86400 % static_cast<std::int64_t>(std::max(1.0, store_settings.checkpoint_s)) != 0 ||
        store_settings.checkpoint_s != std::floor(store_settings.checkpoint_s))
      spdlog::warn(
          "reprocess: [store] checkpoint_s {:g} does not divide a day: runs that stop at a day's end "
          "attribute suppression counts to days otherwise than one pass",
          store_settings.checkpoint_s);
    journal = RawJournal::reader(settings.journal_dir, station, error);
    if (!journal) return false;
    if (!replay.from) replay.from = RawJournal::Position{};
    if (replay.from->file.empty()) replay.from->offset = 0;
    sum.resumed = counters.restored;
    sum.from = replay.from->file.empty() ? std::string("the journal's start")
                                         : fmt::format("{}:{}", replay.from->file, replay.from->offset);
    // The line the run would start with.
    std::optional<RawJournal::Position> next;
    if (journal->replay(
            *replay.from,
            [&](std::string_view, const RawJournal::Position& w) {
              next = w;
              return false;
            },
            error) < 0)
      return false;
    const auto month = [](std::int64_t day) { return format_iso8601(day * kNsPerDay).substr(0, 7); };
    if (!next) {
      sum.nothing_to_do = true;
      sum.message = fmt::format("nothing to do: the journal {} has no line after where the store stands ({})",
                                journal->dir(), sum.from);
    } else if (settings.month_first_day && journal_day(next->file) < *settings.month_first_day) {
      error = fmt::format(
          "--month {}: the store {} stands at {} ({}), before that month: {} must be reprocessed "
          "first (months go in order)",
          month(*settings.month_first_day), path, sum.from, next->file, month(journal_day(next->file)));
      return false;
    } else if (settings.last_day && journal_day(next->file) > *settings.last_day) {
      sum.nothing_to_do = true;
      sum.message = fmt::format(
          "nothing to do: {} was reprocessed already (the store stands at {}, the next file is {})",
          month(*settings.last_day), sum.from, next->file);
    }
    rp.files = ReferenceFiles::open(settings.reference_dir, observatory, error);
    if (!rp.files) return false;
    rp.fed_through = at.data_time.value_or(at.have_frame ? at.last_frame_time : INT64_MIN);
    clock = ServiceClock::data_driven(rp.fed_through == INT64_MIN ? 0 : rp.fed_through);
    return true;
  }

  // The run: the journal's lines from the checkpoint's position through the last day's file, as the
  // restart's replay takes them (the checkpoints the lines call for at each line's position), then a
  // checkpoint where it stopped.
  void reprocess_journal() {
    Reprocess& rp = *reprocessing;
    ReprocessSummary& sum = rp.summary;
    std::optional<RawJournal::Position> after;  // after the last line processed
    bool bounded = false;
    std::string error;
    std::string file;
    const std::int64_t n = journal->replay(
        *replay.from,
        [&](std::string_view line, const RawJournal::Position& where) {
          replay_at = where;
          if (rp.settings.last_day && where.file != file && journal_day(where.file) > *rp.settings.last_day) {
            bounded = true;
            return false;
          }
          file = where.file;
          const std::uint64_t bad = counters.bad_lines;
          handle_line(line, true);
          if (counters.bad_lines != bad && ++sum.bad_lines <= kShownBadLines)
            spdlog::warn("{}:{}: not a frame ({}); dropped and counted, as the live service does",
                         (fs::path(journal->dir()) / where.file).string(), line_number(where),
                         bad_line_reason(line));
          after = RawJournal::Position{where.file, where.offset + static_cast<std::int64_t>(line.size()) + 1};
          return !sum.failed;
        },
        error);
    if (n < 0) {
      sum.failed = true;
      sum.message = error;
    }
    if (sum.bad_lines > kShownBadLines)
      spdlog::warn("... and {} more bad journal lines", sum.bad_lines - kShownBadLines);
    if (!bounded && !sum.failed && after) replay_at = after;
    sum.lines = n > 0 ? static_cast<std::uint64_t>(n) : 0;
    if (replay_at) sum.to = fmt::format("{}:{}", replay_at->file, replay_at->offset);
    // After a failure the last checkpoint taken stays: the store is taken up again from there.
    if (!sum.failed) checkpoint();
    replay_at.reset();
  }

  static constexpr std::uint64_t kShownBadLines = 20;

  // The day of a journal file's name (<station>-YYYY-MM-DD.csv).
  static std::int64_t journal_day(const std::string& name) {
    if (name.size() < 14) return INT64_MIN;
    const auto t = parse_iso8601(name.substr(name.size() - 14, 10) + "T00:00:00Z");
    return t ? floor_div(*t, kNsPerDay) : INT64_MIN;
  }

  // The line number of a position (header lines counted): read for the few bad lines shown.
  std::int64_t line_number(const RawJournal::Position& where) const {
    std::ifstream in(fs::path(journal->dir()) / where.file, std::ios::binary);
    std::int64_t line = 1, read = 0;
    char buf[65536];
    while (read < where.offset && in) {
      in.read(buf, static_cast<std::streamsize>(std::min<std::int64_t>(sizeof buf, where.offset - read)));
      const std::streamsize got = in.gcount();
      if (got <= 0) break;
      line += std::count(buf, buf + got, '\n');
      read += got;
    }
    return line;
  }

  static std::string bad_line_reason(std::string_view line) {
    RawFrame f;
    const std::optional<FrameError> e = parse_raw_frame(line, f);
    if (!e) return "rejected";
    return fmt::format("column {}{}: {}", e->column, e->field.empty() ? "" : " (" + e->field + ")",
                       e->reason);
  }

  // The data's time moves to a frame's `t` (never back): the clock, the reference's minutes up to it,
  // the report due, the retention of a new day.
  bool data_time_passes(TimeNs t) {
    Reprocess& rp = *reprocessing;
    if (rp.summary.failed) return false;
    if (t <= rp.fed_through) return true;
    const bool new_day =
        rp.fed_through == INT64_MIN || floor_div(t, kNsPerDay) != floor_div(rp.fed_through, kNsPerDay);
    if (!feed_reference(t)) return false;
    rp.fed_through = t;
    at.data_time = t;
    clock.set_data_time(t);
    if (report_settings.enabled && (!rp.reports_started || report->due(report_settings))) {
      // The report is made of the rows up to here: everything queued is committed first.
      if (!writer->flush(3600)) {
        rp.summary.failed = true;
        rp.summary.message = fmt::format("store: not committed within an hour ({})", writer->state());
        return false;
      }
      report->schedule(report_settings, export_settings, store_settings.frame_samples);
      report->join();
      rp.reports_started = true;
    }
    if (new_day) writer->push(prune_work(t - static_cast<TimeNs>(store_settings.retention_days * 86400e9)));
    return true;
  }

  // The reference's minutes in (fed_through, t], day file by day file, each to the comparison and the
  // store as the reference thread hands them over.
  bool feed_reference(TimeNs t) {
    Reprocess& rp = *reprocessing;
    const std::int64_t last = floor_div(t, kNsPerDay);
    std::lock_guard l(mu);
    bool pushed = false;
    for (;;) {
      if (rp.next < rp.day.minutes.size()) {
        const ReferenceRow& m = rp.day.minutes[rp.next];
        if (m.time > t) break;
        ++rp.next;
        if (m.time <= rp.fed_through) continue;  // handed over before the checkpoint
        writer->push([m](Store& s) { return s.put_reference(m); });
        comparison->push_reference(m.time, m.x, m.y, m.z, m.f);
        last_reference = std::max(last_reference, m.time);
        ++rp.summary.reference_minutes;
        pushed = true;
        continue;
      }
      if (rp.loaded_day != INT64_MIN && rp.loaded_day >= last) break;
      rp.loaded_day = rp.loaded_day == INT64_MIN
                          ? floor_div(rp.fed_through == INT64_MIN ? t : rp.fed_through, kNsPerDay)
                          : rp.loaded_day + 1;
      rp.next = 0;
      std::string error;
      if (!rp.files->read_day(rp.loaded_day, rp.day, error)) {
        rp.summary.failed = true;
        rp.summary.bad_input = true;
        rp.summary.message = error;
        rp.day = {};
        break;
      }
      if (rp.day.file.empty()) {
        ++rp.summary.missing_reference_days;
        spdlog::warn(
            "reference {}: no day file of {} in {}: its minutes are absent, MOURA's minutes wait the "
            "horizon and go unmatched, as when the live service cannot fetch a day",
            observatory, format_iso8601(rp.loaded_day * kNsPerDay).substr(0, 10), rp.settings.reference_dir);
      } else {
        ++rp.summary.reference_files;
      }
    }
    if (pushed) drain_outputs_locked(true);
    return !rp.summary.failed;
  }

  void housekeeping() {
    ReportSettings rs;
    ExportSettings es;
    bool seconds = false;
    {
      std::lock_guard l(mu);
      rs = report_settings;
      es = export_settings;
      seconds = store_settings.frame_samples;
    }
    report->schedule(rs, es, seconds);
    const auto now = std::chrono::steady_clock::now();
    if (now - health_rate.last >= std::chrono::duration<double>(config.station.health_interval_s)) {
      check_disk();
      publish_health();
    }
    prune();
  }

  // Free space on the filesystems of the store and the raw journal against [store] min_free_mb: a
  // warning below twice it, an error below it (the log once per change, Health while it lasts).
  void check_disk() {
    double min_free_mb;
    {
      std::lock_guard l(mu);
      min_free_mb = store_settings.min_free_mb;
    }
    const StoreSettings& st = config.station.store;
    std::vector<std::string> dirs{
        fs::path(st.path).has_parent_path() ? fs::path(st.path).parent_path().string() : std::string(".")};
    if (!st.raw_dir.empty()) dirs.push_back(st.raw_dir);
    std::set<dev_t> seen;
    int level = 0;
    std::string note;
    for (const std::string& d : dirs) {
      struct stat sb {};
      struct statvfs vb {};
      if (::stat(d.c_str(), &sb) != 0 || !seen.insert(sb.st_dev).second || ::statvfs(d.c_str(), &vb) != 0)
        continue;
      const double free_mb = static_cast<double>(vb.f_bavail) * static_cast<double>(vb.f_frsize) / (1 << 20);
      const int l = free_mb < min_free_mb ? 2 : free_mb < 2 * min_free_mb ? 1 : 0;
      if (l == 0) continue;
      level = std::max(level, l);
      note += fmt::format("{}disk {}: {:.1f} MiB free on {} ([store] min_free_mb {:g}{})",
                          note.empty() ? "" : "; ", l == 2 ? "nearly full" : "space low", free_mb, d,
                          min_free_mb, l == 2 ? "" : ": the warning comes at twice it");
    }
    if (level != disk_level) {
      if (level == 2)
        spdlog::error("{}", note);
      else if (level == 1)
        spdlog::warn("{}", note);
      else
        spdlog::info("disk: free space above twice [store] min_free_mb again");
      disk_level = level;
    }
    std::lock_guard l(mu);
    disk_note = note;
  }

  // Retention, once a day, counted back from the data's time or the clock's, whichever is earlier:
  // a system clock stepped years ahead, or old frames fed through a file input, must not prune
  // the store and the journal empty.
  void prune() {
    TimeNs t;
    double retention_days, raw_retention_days;
    {
      std::lock_guard l(mu);
      if (!at.have_frame) return;
      t = std::min(clock.now(), at.last_frame_time);
      retention_days = store_settings.retention_days;
      raw_retention_days = store_settings.raw_retention_days;
    }
    const std::int64_t day = floor_div(t, kNsPerDay);
    if (day == pruned_day) return;
    pruned_day = day;
    // Once a day of data, the heap (service/heap.hpp): "in use" growing is a leak, "held" alone
    // fragmentation.
    if (const HeapFigures h = heap_figures(); h.known) spdlog::info("memory: {}", heap_text(h));
    const TimeNs before = t - static_cast<TimeNs>(retention_days * 86400e9);
    writer->push(prune_work(before));
    if (!journal) return;
    // The journal's own retention, never past the file the stored checkpoint's replay starts in.
    const TimeNs raw_before = t - static_cast<TimeNs>(raw_retention_days * 86400e9);
    std::string needed;
    bool stored;
    {
      std::lock_guard l(checkpoint_mu);
      needed = checkpoint_file;
      stored = checkpoint_stored;
    }
    if (const int n = journal->prune(floor_div(raw_before, kNsPerDay), needed, stored && needed.empty());
        n > 0)
      spdlog::info("raw journal: {} day file(s) before {} deleted ([store] raw_retention_days {:g})", n,
                   format_iso8601(floor_div(raw_before, kNsPerDay) * kNsPerDay).substr(0, 10),
                   raw_retention_days);
  }

  void publish_health() {
    const auto now = std::chrono::steady_clock::now();
    const TimeNs t = clock.now();
    std::lock_guard l(mu);
    dds::HealthStatus h;
    h.time = t;
    h.uptime_s = std::chrono::duration<double>(now - started).count();
    h.frame_rate_hz = health_rate.update(now, counters.frames, t);
    h.last_reference = last_reference;
    h.alignment_backlog = comparison->held_minutes();
    h.store_state = writer->state();
    h.detail = health_detail_locked();
    dds->write(dds::health_sample(station, h, comparison->frame_check()));
  }

  // What is wrong, for Health ("" when nothing is).
  std::string health_detail_locked() const {
    std::string detail;
    const std::string fetch_error = reference ? reference->fetch_error() : std::string();
    if (!input_error.empty()) detail += "input: " + input_error;
    if (journal && (journal->held() > 0 || journal->lost() > 0))
      detail += fmt::format("{}raw journal: {} line(s) held in memory until the disk takes them, {} lost{}",
                            detail.empty() ? "" : "; ", journal->held(), journal->lost(),
                            journal->held() > 0 ? ", checkpoints held back" : "");
    if (!disk_note.empty()) detail += (detail.empty() ? "" : "; ") + disk_note;
    if (!fetch_error.empty()) detail += std::string(detail.empty() ? "" : "; ") + "reference: " + fetch_error;
    if (const std::size_t b = writer->backlog(); b > 10000)
      detail += fmt::format("{}store backlog {}", detail.empty() ? "" : "; ", b);
    if (const std::uint64_t n = writer->dropped(); n > 0)
      detail += fmt::format(
          "{}store dropped {} queued write(s) (queue full), checkpoints held back: a restart makes "
          "them again from the raw journal",
          detail.empty() ? "" : "; ", n);
    if (const std::uint64_t n = writer->refused(); n > 0)
      detail += fmt::format("{}store refused {} write(s): {}", detail.empty() ? "" : "; ", n,
                            writer->last_refused());
    return detail;
  }
};

Service::Service() : impl_(std::make_unique<Impl>()) {}

Service::~Service() {
  stop();
}

std::unique_ptr<Service> Service::create(ServiceOptions options, std::string& error, bool* bad_input) {
  std::unique_ptr<Service> svc(new Service);
  Impl& s = *svc->impl_;
  s.configure(options.config);
  std::unique_ptr<Store> store = open_store(s.config.station.store.path, error);
  if (!store) return nullptr;
  if (options.reprocess) {
    if (!s.open_reprocess(*store, *options.reprocess, error)) {
      if (bad_input) *bad_input = true;
      return nullptr;
    }
    const std::int64_t next_report_day = ReportScheduler::next_day(*store);
    s.writer = std::make_unique<StoreWriter>(std::move(store));
    s.dds = dds::Publisher::none();
    s.make_units(next_report_day);
    return svc;
  }
  s.restore(*store);
  const std::int64_t next_report_day = ReportScheduler::next_day(*store);
  s.writer = std::make_unique<StoreWriter>(std::move(store));
  if (!s.open_journal(error) || !s.open_dds(error) || !s.open_source(options.simulator_truth, error))
    return nullptr;
  s.make_units(next_report_day);
  if (s.config.station.hapi.enabled) {
    HapiServerOptions ho;
    ho.settings = s.config.station.hapi;
    ho.store_path = s.config.station.store.path;
    ho.station = s.station;
    ho.observatory = s.observatory;
    ho.export_ = s.config.station.export_;
    s.hapi = HapiServer::start(ho, error);
    if (!s.hapi) return nullptr;
  }
  return svc;
}

void Service::start() {
  Impl& s = *impl_;
  spdlog::info("serving station {} (input {}, reference {} at {}, store {})", s.station, s.source->name(),
               s.observatory, s.config.station.reference.base_url, s.config.station.store.path);
  s.fusion_thread = std::thread([&s] { s.fusion_loop(); });
  s.reference->start();
}

ReprocessSummary Service::reprocess() {
  Impl& s = *impl_;
  ReprocessSummary& sum = s.reprocessing->summary;
  if (!sum.nothing_to_do) {
    spdlog::info("reprocess: station {} from {}{} (journal {}, reference {} in {}, store {})", s.station,
                 sum.from, sum.resumed ? ", the store's checkpoint" : "", s.journal->dir(), s.observatory,
                 s.reprocessing->settings.reference_dir, s.config.station.store.path);
    s.reprocess_journal();
  }
  if (!s.writer->flush(3600) && !sum.failed) {
    sum.failed = true;
    sum.message = fmt::format("store: not committed within an hour ({})", s.writer->state());
  }
  if (!sum.failed && (s.writer->dropped() > 0 || s.writer->refused() > 0)) {
    sum.failed = true;
    sum.message = fmt::format("store: {} write(s) dropped, {} refused ({})", s.writer->dropped(),
                              s.writer->refused(), s.writer->last_refused());
  }
  stop();
  const ServiceCounters c = counters();
  sum.frames = c.frames;
  sum.minutes = c.minutes;
  sum.estimates = c.estimates;
  sum.checkpoints = c.checkpoints;
  sum.reports = c.reports;
  return sum;
}

bool Service::finished() const {
  return impl_->done;
}

bool Service::ready() const {
  return impl_->ready;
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
  if (s.hapi) s.hapi->stop();
  if (s.reference) s.reference->stop();
  if (s.fusion_thread.joinable()) s.fusion_thread.join();
  if (s.report) s.report->join();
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
  if (!(s.reference->settings() == b.reference)) {
    s.reference->reconfigure(b.reference);
    out.push_back("[reference] changed: the client starts again with the new settings");
  }
  if (s.store_settings.retention_days != b.store.retention_days ||
      s.store_settings.frame_samples != b.store.frame_samples ||
      s.store_settings.raw_retention_days != b.store.raw_retention_days ||
      s.store_settings.min_free_mb != b.store.min_free_mb) {
    s.store_settings.retention_days = b.store.retention_days;
    s.store_settings.frame_samples = b.store.frame_samples;
    s.store_settings.raw_retention_days = b.store.raw_retention_days;
    s.store_settings.min_free_mb = b.store.min_free_mb;
    out.push_back("[store] retention_days, raw_retention_days, min_free_mb and frame_samples applied");
  }
  if (!(s.report_settings == b.report)) {
    s.report_settings = b.report;
    out.push_back("[report] applied");
  }
  if (!(s.export_settings == b.export_)) {
    s.export_settings = b.export_;
    out.push_back("[export] applied");
  }
  const auto needs_restart = [&](bool changed, const char* what) {
    if (changed) out.push_back(fmt::format("{} changed: needs a restart (kept as it was)", what));
  };
  needs_restart(state_fingerprint(s.config) != state_fingerprint(next), "the calibration or [comparison]");
  needs_restart(!(a.dds == b.dds), "[dds]");
  needs_restart(!(a.input == b.input) || !(s.config.simulator == next.simulator), "[input] or [simulator]");
  needs_restart(!(a.hapi == b.hapi), "[hapi]");
  needs_restart(!(a.activity == b.activity), "[activity]");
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
  ServiceCounters c;
  {
    std::lock_guard l(impl_->mu);
    c = impl_->counters;
  }
  if (impl_->reference) {
    const ReferencePoller::Counters r = impl_->reference->counters();
    c.reference_minutes = r.minutes;
    c.fetch_requests = r.requests;
    c.fetch_failures = r.failures;
  }
  if (impl_->report) c.reports = impl_->report->reports();
  return c;
}

const ServiceClock& Service::clock() const {
  return impl_->clock;
}

std::string Service::status_line() const {
  const ServiceCounters c = counters();
  const std::string heap = heap_text(heap_figures());
  return fmt::format("{} frames, {} minutes, {} reference minutes, {} estimates{}{}", c.frames, c.minutes,
                     c.reference_minutes, c.estimates, heap.empty() ? "" : ", ", heap);
}

}  // namespace moura
