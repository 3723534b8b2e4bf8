// The aligner's join (docs/architecture.md §1): MOURA minutes and reference minutes, by minute. The reference
// comes late and out of order (hours, days), so a MOURA minute is held until its reference minute
// arrives or the horizon has passed, and released in time order: the oldest held minute goes when it
// is matched, or when the newest MOURA minute is more than `horizon` later (then unmatched).
//
// Time comes with the data: the watermark is the newest MOURA minute (advance_to() moves it, e.g.
// on a clock tick in the service). Memory is bounded by the horizon: MOURA minutes within it, and
// reference minutes from watermark − horizon to watermark + horizon; a reference minute older than
// that can match nothing any more and is counted late, one beyond it is counted early and dropped
// (the batch driver feeds both streams merged in time); before the first MOURA minute, the newest
// 2·horizon of reference minutes are kept.
#pragma once

#include <algorithm>
#include <cstddef>
#include <deque>
#include <iterator>
#include <map>
#include <optional>
#include <utility>

#include "core/time.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

template <class Moura, class Reference>
struct AlignedMinute {
  TimeNs minute = 0;
  Moura moura;
  std::optional<Reference> reference;  // nullopt: the horizon passed without it
};

// Checkpoints: every field (a new one goes here too).
template <class Archive, class Moura, class Reference>
void serialize(Archive& ar, AlignedMinute<Moura, Reference>& a) {
  ar(a.minute, a.moura, a.reference);
}

struct AlignerCounts {
  std::size_t matched = 0, unmatched = 0;
  std::size_t late_reference = 0, early_reference = 0, duplicate = 0, out_of_order = 0;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, AlignerCounts& c) {
  ar(c.matched, c.unmatched, c.late_reference, c.early_reference, c.duplicate, c.out_of_order);
}

template <class Moura, class Reference>
class MinuteAligner {
 public:
  using Output = AlignedMinute<Moura, Reference>;

  explicit MinuteAligner(TimeNs horizon) : horizon_(horizon) {}

  static TimeNs to_minute(TimeNs t) { return floor_div(t + kNsPerMinute / 2, kNsPerMinute) * kNsPerMinute; }

  void push_moura(TimeNs time, Moura value) {
    const TimeNs m = to_minute(time);
    if (have_watermark_ && m <= newest_moura_) {
      ++(m == newest_moura_ ? counts_.duplicate : counts_.out_of_order);
      return;
    }
    newest_moura_ = m;
    Output o{m, std::move(value), std::nullopt};
    if (auto it = reference_.find(m); it != reference_.end()) {
      o.reference = std::move(it->second);
      reference_.erase(it);
    }
    held_.push_back(std::move(o));
    advance_to(m);
  }

  void push_reference(TimeNs time, Reference value) {
    const TimeNs m = to_minute(time);
    if (have_watermark_ && m < watermark_ - horizon_) {
      ++counts_.late_reference;
      return;
    }
    if (have_watermark_ && m > watermark_ + horizon_) {
      ++counts_.early_reference;
      return;
    }
    // A held MOURA minute waiting for it? held_ is in time order.
    if (!held_.empty() && m >= held_.front().minute && m <= held_.back().minute) {
      auto it = std::lower_bound(held_.begin(), held_.end(), m,
                                 [](const Output& o, TimeNs t) { return o.minute < t; });
      if (it != held_.end() && it->minute == m) {
        if (it->reference)
          ++counts_.duplicate;
        else
          it->reference = std::move(value);
        release();
        return;
      }
    }
    if (m <= newest_moura_ && have_watermark_) {
      // Its MOURA minute is absent (a gap) or already released: nothing to join.
      ++counts_.late_reference;
      return;
    }
    if (!reference_.emplace(m, std::move(value)).second) ++counts_.duplicate;
    // Before the first MOURA minute there is no watermark to bound the wait: keep the newest
    // 2·horizon of reference minutes, the most a MOURA stream could still come back for.
    const auto cap = static_cast<std::size_t>(2 * horizon_ / kNsPerMinute + 2);
    while (reference_.size() > cap) {
      reference_.erase(reference_.begin());
      ++counts_.late_reference;
    }
  }

  // Moves the watermark (never back) and releases what it can.
  void advance_to(TimeNs now) {
    if (!have_watermark_ || now > watermark_) watermark_ = now;
    have_watermark_ = true;
    while (!reference_.empty() && reference_.begin()->first < watermark_ - horizon_) {
      reference_.erase(reference_.begin());
      ++counts_.late_reference;
    }
    release();
  }

  // Releases every held minute regardless of the horizon (end of a batch run).
  void finish() {
    for (Output& o : held_)
      ++(o.reference ? counts_.matched : counts_.unmatched), ready_.push_back(std::move(o));
    held_.clear();
  }

  std::optional<Output> pop() {
    if (ready_.empty()) return std::nullopt;
    Output o = std::move(ready_.front());
    ready_.pop_front();
    return o;
  }

  const AlignerCounts& counts() const { return counts_; }
  std::size_t held() const { return held_.size(); }
  std::size_t held_reference() const { return reference_.size(); }

 private:
  void release() {
    while (!held_.empty() && (held_.front().reference || held_.front().minute < watermark_ - horizon_)) {
      ++(held_.front().reference ? counts_.matched : counts_.unmatched);
      ready_.push_back(std::move(held_.front()));
      held_.pop_front();
    }
  }

  TimeNs horizon_;
  // The state from here on, all of it in serialize() (checkpoints): a new member goes there too.
  bool have_watermark_ = false;
  TimeNs watermark_ = 0;
  TimeNs newest_moura_ = 0;
  std::deque<Output> held_;
  std::map<TimeNs, Reference> reference_;
  std::deque<Output> ready_;
  AlignerCounts counts_;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(have_watermark_, watermark_, newest_moura_, held_, reference_, ready_, counts_);
  }
};

}  // namespace moura
