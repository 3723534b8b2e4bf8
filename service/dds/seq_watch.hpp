// Continuity of CalibratedSample.seq per station, as a client sees it: the witness of samples that did
// not reach it (Cyclone 0.10.2 counts no loss in sample_lost; docs/dds.md). seq is the instrument's
// frame counter, an unsigned 32-bit number: it wraps, and a restarted instrument starts it again, so a
// step back is a restart, not 4 billion missing. A gap is what this client did not get: lost on the
// way, or never published (a line the station could not read, or a frame it dropped whole).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>

namespace moura::dds {

class SeqWatch {
 public:
  struct Step {
    std::uint64_t missing = 0;  // seqs skipped before this one
    bool back = false;          // seq went back (a restart), or repeated: continuity starts again
    std::uint32_t previous = 0;
  };
  struct Counts {
    std::uint64_t received = 0, missing = 0, gaps = 0, backs = 0;
  };

  Step see(std::string_view station, std::uint32_t seq) {
    auto it = stations_.find(station);
    if (it == stations_.end()) it = stations_.emplace(std::string(station), Entry{}).first;
    Entry& e = it->second;
    Step step;
    step.previous = e.last;
    if (e.counts.received++ > 0) {
      // Modulo 2^32: a step forward of less than half the range is the counter going on (wrapping
      // included); anything else, or the same seq again, is a new start.
      const std::uint32_t ahead = seq - e.last;
      if (ahead == 0 || ahead >= 0x80000000u) {
        step.back = true;
        ++e.counts.backs;
      } else if (ahead > 1) {
        step.missing = ahead - 1;
        e.counts.missing += step.missing;
        ++e.counts.gaps;
      }
    }
    e.last = seq;
    return step;
  }

  // Per station, in name order.
  std::map<std::string, Counts, std::less<>> counts() const {
    std::map<std::string, Counts, std::less<>> out;
    for (const auto& [name, e] : stations_)
      out.emplace(name, e.counts);
    return out;
  }

 private:
  struct Entry {
    std::uint32_t last = 0;  // meaningful once counts.received > 0
    Counts counts;
  };
  std::map<std::string, Entry, std::less<>> stations_;
};

}  // namespace moura::dds
