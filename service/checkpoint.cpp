#include "service/checkpoint.hpp"

#include <algorithm>
#include <limits>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "fusion/raw_frame.hpp"

namespace moura {

using Json = nlohmann::json;

namespace {

// The store's state names and the meta row's version: kept as they are, so that a checkpoint made by
// an earlier build of this version is restored.
constexpr const char* kCheckpointMeta = "checkpoint.meta";
constexpr const char* kCheckpointState = "checkpoint.comparison";
constexpr int kCheckpointVersion = 1;

// A field of the meta row as a number of type T: an integer within T's range, else nullopt (a
// damaged row: the checkpoint is refused rather than a value read wrong, or an exception thrown).
template <class T>
std::optional<T> integer_field(const Json& meta, const char* key, std::string& why) {
  const auto it = meta.find(key);
  if (it == meta.end()) {
    why = fmt::format("\"{}\" is missing", key);
    return std::nullopt;
  }
  if (it->is_number_unsigned()) {
    const auto v = it->get<std::uint64_t>();
    if (v <= static_cast<std::uint64_t>(std::numeric_limits<T>::max())) return static_cast<T>(v);
  } else if (it->is_number_integer()) {
    const auto v = it->get<std::int64_t>();
    if (v >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
        (v < 0 || static_cast<std::uint64_t>(v) <= static_cast<std::uint64_t>(std::numeric_limits<T>::max())))
      return static_cast<T>(v);
  }
  why = fmt::format("\"{}\" is {}, not an integer of its range", key, it->dump());
  return std::nullopt;
}

std::optional<std::string> string_field(const Json& meta, const char* key, std::string& why) {
  const auto it = meta.find(key);
  if (it != meta.end() && it->is_string()) return it->get<std::string>();
  why = it == meta.end() ? fmt::format("\"{}\" is missing", key)
                         : fmt::format("\"{}\" is {}, not a string", key, it->dump());
  return std::nullopt;
}

// What restore() reads of the meta row, every field checked.
struct Meta {
  std::string fingerprint, journal_file, made;
  TimeNs last_frame_ns = 0;
  std::uint32_t last_seq = 0;
  std::int64_t checkpoint_key = INT64_MIN, journal_offset = 0;
  std::uint64_t input_lines = 0;
  std::vector<std::uint64_t> counts;
  std::optional<input::FilePosition> input;
  std::uint64_t input_after = 0;
  std::optional<TimeNs> data_time;
};

std::optional<Meta> parse_meta(const Json& j, std::string& why) {
  Meta m;
  const auto fp = string_field(j, "fingerprint", why);
  const auto last = fp ? integer_field<TimeNs>(j, "last_frame_ns", why) : std::nullopt;
  const auto seq = last ? integer_field<std::uint32_t>(j, "last_seq", why) : std::nullopt;
  const auto key = seq ? integer_field<std::int64_t>(j, "checkpoint_key", why) : std::nullopt;
  const auto lines = key ? integer_field<std::uint64_t>(j, "input_lines", why) : std::nullopt;
  const auto file = lines ? string_field(j, "journal_file", why) : std::nullopt;
  const auto offset = file ? integer_field<std::int64_t>(j, "journal_offset", why) : std::nullopt;
  if (!offset) return std::nullopt;
  if (file->find('/') != std::string::npos || *offset < 0) {
    why = fmt::format("the journal position {}:{} is not one", *file, *offset);
    return std::nullopt;
  }
  m.fingerprint = *fp;
  m.last_frame_ns = *last;
  m.last_seq = *seq;
  m.checkpoint_key = *key;
  m.input_lines = *lines;
  m.journal_file = *file;
  m.journal_offset = *offset;
  if (const auto it = j.find("counts"); it != j.end()) {
    if (!it->is_array()) {
      why = "\"counts\" is not a list";
      return std::nullopt;
    }
    for (const Json& c : *it) {
      if (!c.is_number_unsigned() && !(c.is_number_integer() && c.get<std::int64_t>() >= 0)) {
        why = fmt::format("\"counts\" holds {}, not a count", c.dump());
        return std::nullopt;
      }
      m.counts.push_back(c.get<std::uint64_t>());
    }
  }
  // Where a file input stood (absent in checkpoints of earlier builds, and for other inputs).
  if (const auto it = j.find("input_file"); it != j.end()) {
    const auto dev = integer_field<std::uint64_t>(j, "input_device", why);
    const auto ino = dev ? integer_field<std::uint64_t>(j, "input_inode", why) : std::nullopt;
    const auto at = ino ? integer_field<std::int64_t>(j, "input_offset", why) : std::nullopt;
    const auto name = at ? string_field(j, "input_file", why) : std::nullopt;
    if (!name) return std::nullopt;
    if (*at < 0) {
      why = fmt::format("\"input_offset\" {} is negative", *at);
      return std::nullopt;
    }
    const auto after = name ? integer_field<std::uint64_t>(j, "input_after", why) : std::nullopt;
    if (!after) return std::nullopt;
    m.input = input::FilePosition{*name, *dev, *ino, *at};
    m.input_after = *after;
  }
  if (j.contains("data_time_ns")) {
    const auto t = integer_field<TimeNs>(j, "data_time_ns", why);
    if (!t) return std::nullopt;
    m.data_time = *t;
  }
  if (const auto it = j.find("made"); it != j.end() && it->is_string()) m.made = it->get<std::string>();
  return m;
}

}  // namespace

Checkpoints::Checkpoints(std::string station, std::string fingerprint)
    : station_(std::move(station)), fingerprint_(std::move(fingerprint)) {}

bool Checkpoints::present(Store& store) {
  return store.state(kCheckpointMeta).has_value();
}

Checkpoints::Counts Checkpoints::counts_of(const FrameCheckStats& s) {
  Counts c{};
  for (std::size_t i = 0; i < kAxisCount; ++i)
    for (std::size_t k = 0; k < kAxisReasonCount; ++k)
      c[i * kAxisReasonCount + k] = s.axis[i][k];
  std::size_t b = kAxisCount * kAxisReasonCount;
  for (const FrameDropCounter& d : kFrameDropCounters)
    c[b++] = s.*d.count;
  for (std::size_t k = 0; k < kChannelCount; ++k)
    c[b++] = s.channel_spikes[k];
  return c;
}

// (axis, reason) of a flattened count: whole-frame drops are stored with axis "frame", the other
// channels' spikes with the channel's name (TMP1, TMP2, VREG, ACC) and reason "spike".
std::pair<std::string, std::string> Checkpoints::count_name(std::size_t j) {
  if (j < kAxisCount * kAxisReasonCount)
    return {kAxisNames[j / kAxisReasonCount],
            std::string(to_string(static_cast<AxisReason>(j % kAxisReasonCount)))};
  j -= kAxisCount * kAxisReasonCount;
  if (j < kFrameDrops) return {"frame", std::string(kFrameDropCounters[j].name)};
  return {kChannelNames[j - kFrameDrops], std::string(to_string(AxisReason::spike))};
}

Checkpoints::Restored Checkpoints::restore(Store& store, const std::string& observatory, double horizon_s,
                                           const std::function<std::unique_ptr<Comparison>()>& make) {
  Restored r;
  std::optional<Json> meta;
  std::optional<std::string> blob;
  if (auto m = store.state(kCheckpointMeta)) {
    meta = Json::parse(*m, nullptr, false);
    if (meta->is_discarded() || !meta->is_object()) meta.reset();
    blob = store.state(kCheckpointState);
  }
  r.comparison = make();
  if (!meta || !blob) {
    if (store.state(kCheckpointMeta))
      spdlog::error("checkpoint: its meta row is not a JSON object (damaged); the estimators start afresh");
    return r;
  }
  std::string why;
  const auto version = meta->find("version");
  if (version == meta->end() || !version->is_number_integer() ||
      version->get<std::int64_t>() != kCheckpointVersion) {
    spdlog::warn("checkpoint: version {} is not this program's ({}); the estimators start afresh",
                 version == meta->end() ? "none" : version->dump(), kCheckpointVersion);
    return r;
  }
  const std::optional<Meta> m = parse_meta(*meta, why);
  if (!m) {
    spdlog::error("checkpoint: its meta row is damaged ({}); refused, the estimators start afresh", why);
    return r;
  }
  const std::string& fp = m->fingerprint;
  if (fp != fingerprint_) {
    spdlog::warn(
        "checkpoint: made under another calibration or [comparison] (fingerprint {} → {}); the "
        "estimators start afresh",
        fp, fingerprint_);
    return r;
  }
  if (!r.comparison->restore_state(*blob, why)) {
    spdlog::error("checkpoint: cannot be restored ({}); the estimators start afresh", why);
    r.comparison = make();
    return r;
  }
  r.restored = true;
  StreamPosition& p = r.position;
  p.last_frame_time = m->last_frame_ns;
  p.last_seq = m->last_seq;
  p.have_frame = true;
  p.last_day = floor_div(p.last_frame_time, kNsPerDay);
  p.checkpoint_key = m->checkpoint_key;
  p.input_lines = m->input_lines;
  p.input = m->input;
  p.input_after = m->input_after;
  p.data_time = m->data_time;
  for (std::size_t j = 0; j < std::min(m->counts.size(), kCounts); ++j)
    at_checkpoint_[j] = m->counts[j];
  r.journal = RawJournal::Position{m->journal_file, m->journal_offset};
  spdlog::info("checkpoint: restored (last frame {}, made {})", format_iso8601(p.last_frame_time), m->made);
  // The reference minutes the comparison may still be waiting for.
  const TimeNs from = p.last_frame_time - static_cast<TimeNs>((horizon_s + 86400) * 1e9);
  r.reference = store.reference_minutes(observatory, from, INT64_MAX);
  return r;
}

StoreWriter::CheckpointWork Checkpoints::take(const Comparison& comparison, const StreamPosition& at,
                                              const RawJournal::Position& journal, TimeNs made) {
  const Counts now = counts_of(comparison.frame_check());
  const std::int64_t day = floor_div(at.last_frame_time, kNsPerDay);
  std::vector<std::pair<std::size_t, std::int64_t>> delta;
  for (std::size_t j = 0; j < kCounts; ++j)
    if (now[j] > at_checkpoint_[j])
      delta.emplace_back(j, static_cast<std::int64_t>(now[j] - at_checkpoint_[j]));
  Json meta{{"version", kCheckpointVersion},
            {"fingerprint", fingerprint_},
            {"station", station_},
            {"last_frame_ns", at.last_frame_time},
            {"last_seq", at.last_seq},
            {"checkpoint_key", at.checkpoint_key},
            {"input_lines", at.input_lines},
            {"journal_file", journal.file},
            {"journal_offset", journal.offset},
            {"counts", now},
            {"made", format_iso8601(made)}};
  if (at.input) {
    meta["input_file"] = at.input->file;
    meta["input_device"] = at.input->device;
    meta["input_inode"] = at.input->inode;
    meta["input_offset"] = at.input->offset;
    meta["input_after"] = at.input_after;
  }
  if (at.data_time) meta["data_time_ns"] = *at.data_time;
  std::string blob = comparison.save_state();
  at_checkpoint_ = now;
  StoreWriter::CheckpointWork work;
  if (!delta.empty())
    work.increments = [delta, day, st = station_](Store& s) {
      for (const auto& [j, n] : delta) {
        const auto [axis, reason] = count_name(j);
        if (const int rc = s.add_suppressions(st, day, axis, reason, n); rc != SQLITE_OK) return rc;
      }
      return SQLITE_OK;
    };
  work.state = [meta = meta.dump(), blob = std::move(blob)](Store& s) {
    if (const int rc = s.put_state(kCheckpointState, blob); rc != SQLITE_OK) return rc;
    return s.put_state(kCheckpointMeta, meta);
  };
  return work;
}

std::optional<JournaledFrame> last_journaled_frame(const RawJournal& journal,
                                                   const RawJournal::Position& from) {
  std::string why;
  JournaledFrame last;
  journal.replay(
      from,
      [&](std::string_view line) {
        RawFrame f;
        if (!parse_raw_frame(line, f) && f.time > last.time) last = {f.time, f.seq};
      },
      why);
  if (last.time > 0) return last;
  return std::nullopt;
}

}  // namespace moura
