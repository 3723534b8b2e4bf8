// The service's checkpoint (docs/service.md, "Restart without loss"): the comparison's whole state
// (Comparison::save_state), where the instrument's stream and the raw journal stand, and the
// suppression counts, stored in the store's state table under "checkpoint.meta" (JSON) and
// "checkpoint.comparison" (the blob) in one transaction; and the restore of it at start.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fusion/comparison.hpp"
#include "service/input.hpp"
#include "service/journal.hpp"
#include "service/store.hpp"

namespace moura {

// Where the fusion thread stands in the instrument's stream: what a checkpoint records and a restore
// resumes from.
struct StreamPosition {
  bool have_frame = false;
  TimeNs last_frame_time = 0;
  std::uint32_t last_seq = 0;
  std::int64_t last_day = 0;                // the last frame's day
  std::int64_t checkpoint_key = INT64_MIN;  // the last frame's checkpoint period
  std::uint64_t input_lines = 0;            // lines taken from the input
  // A file input's place before the line being handled (a followed file's across rotation): where a
  // restart reads it again from (service/input.hpp).
  std::optional<input::FilePosition> input;
  std::uint64_t input_after = 0;  // lines after `input` already handled (from the journal's replay)
  // `moura reprocess`: the data's time (the newest frame's), through which the reference files' minutes
  // were handed to the comparison; absent in the live service's checkpoints.
  std::optional<TimeNs> data_time;
};

class Checkpoints {
 public:
  // `fingerprint`: state_fingerprint of the configuration; a checkpoint made under another one is not
  // restored.
  Checkpoints(std::string station, std::string fingerprint);
  // Whether the store holds a checkpoint (restorable or not).
  static bool present(Store& store);

  struct Restored {
    std::unique_ptr<Comparison> comparison;  // from the checkpoint, or afresh
    bool restored = false;                   // the rest is set only when restored
    StreamPosition position;
    RawJournal::Position journal;         // its lines after this are to be processed again
    std::vector<ReferenceRow> reference;  // the stored minutes the comparison may still wait for
  };
  // The comparison (made by `make`) with the store's checkpoint put into it, when there is one made by
  // this program's version under the same fingerprint; else afresh, with a warning saying why.
  // `horizon_s`: [comparison] horizon_s, how late a reference minute the comparison still takes.
  Restored restore(Store& store, const std::string& observatory, double horizon_s,
                   const std::function<std::unique_ptr<Comparison>()>& make);

  // The store work of a checkpoint of `comparison` at `at`, made at `made` (the service's clock): its
  // meta row and its blob (the state), and the suppression counts since the last one (the increments),
  // committed in one transaction (StoreWriter::push_checkpoint; a newer checkpoint takes over the
  // increments of one still waiting).
  StoreWriter::CheckpointWork take(const Comparison& comparison, const StreamPosition& at,
                                   const RawJournal::Position& journal, TimeNs made);

 private:
  // Cumulative suppression counts, flattened: [axis × reason], the whole-frame drops, then the other
  // channels' spikes (appended last: the indices before are those of earlier versions' meta rows).
  static constexpr std::size_t kFrameDrops = kFrameDropCounters.size();
  static constexpr std::size_t kCounts = kAxisCount * kAxisReasonCount + kFrameDrops + kChannelCount;
  using Counts = std::array<std::uint64_t, kCounts>;
  static Counts counts_of(const FrameCheckStats& s);
  static std::pair<std::string, std::string> count_name(std::size_t j);

  std::string station_, fingerprint_;
  Counts at_checkpoint_{};
};

// The last frame journaled after `from`, which the replay gives again: the simulator goes on after it.
struct JournaledFrame {
  TimeNs time = 0;
  std::uint32_t seq = 0;
};
std::optional<JournaledFrame> last_journaled_frame(const RawJournal& journal,
                                                   const RawJournal::Position& from);

}  // namespace moura
