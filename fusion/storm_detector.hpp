// Storm flags from the horizontal intensity H = √(X² + Y²) of one stream (docs/architecture.md §1), the way
// the paper reads its Fig. 15: a storm is a drop of H from its quiet level.
//
// ΔH = H − (quiet level + quiet daily variation). The baseline is causal and learnt only from quiet
// samples: a slow level (time constant 2 days) plus a quiet-day curve of 48 half-hour bins (time
// constant 3 days), re-centred daily; both the mean of those samples, or an upper expectile of them
// (baseline_expectile: the quiet-day level, which the ring current only lowers). Warm-up: the level
// starts as the median H of the first hour (no flags before); the daily curve is learnt during the first
// quiet day from its own samples, and a bin not yet learnt takes the value of the last learnt bin, so a storm
// on the first day still stands out against the held value. A stream that starts inside a storm gets a wrong
// level.
//
// Classes follow Dst (Loewe & Prölss 1997 style thresholds), applied to the trailing one-hour mean
// of ΔH — Dst is an hourly index — and only once it has stayed below the weak threshold for
// confirm_h (2 h), which keeps substorm bays from being called storms. With latitude scaling, ΔH
// is divided by cos λ (the ring current's field is along the dipole axis, so a station sees
// Dst·cos λ), λ being the dipole latitude from the stream's own mean inclination (tan I = 2 tan λ)
// or configured, clamped to |λ| ≤ 50°: poleward of that the auroral electrojets, not the ring
// current, dominate ΔH and a larger factor would only inflate them.
//
// Spikes: a running median of 5 samples (2 samples of latency; times are those of the centre
// sample). Gaps: no baseline update across them; windows are by time. One detector per stream.
// Input: minute values (second data go through the minute filter first). O(1) per sample.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/time.hpp"
#include "fusion/state_archive.hpp"

namespace moura {

enum class StormClass { weak, moderate, intense, severe, extreme };
std::string_view to_string(StormClass c);

struct StormThresholds {  // nT (Dst-equivalent ΔH)
  double weak = -30, moderate = -50, intense = -100, severe = -200, extreme = -350;
};
// nullopt above the weak threshold.
std::optional<StormClass> classify(double delta_h_nt, const StormThresholds& t = {});

struct SuddenCommencement {
  TimeNs time = 0;          // start of the rise
  double amplitude_nt = 0;  // rise of H from the lowest of the 5 minutes before, to its top in the
                            // 5 minutes after it was seen (station nT, unscaled)
};

struct StormEvent {
  std::string source;
  TimeNs onset = 0;              // when ΔH crossed below the weak threshold
  TimeNs minimum_time = 0;       // centre of the hour of the lowest hourly mean
  double delta_h_nt = 0;         // lowest hourly mean ΔH, station nT (observed)
  double delta_h_scaled_nt = 0;  // the same, Dst-equivalent (× latitude_scale): the class is decided from it
  double delta_h_min_1min_nt = 0;  // lowest despiked ΔH sample, station nT (unscaled)
  TimeNs delta_h_min_1min_time = 0;
  StormClass storm_class = StormClass::weak;
  std::optional<TimeNs> end;  // hourly mean back above weak/2 (for recovery_hold_h); nullopt: open
  std::optional<SuddenCommencement> sudden_commencement;
  bool baseline_reset = false;  // closed because it outlasted max_event_days (a baseline jump?)
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, SuddenCommencement& c) {
  ar(c.time, c.amplitude_nt);
}

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, StormEvent& e) {
  ar(e.source, e.onset, e.minimum_time, e.delta_h_nt, e.delta_h_scaled_nt, e.delta_h_min_1min_nt,
     e.delta_h_min_1min_time, e.storm_class, e.end, e.sudden_commencement, e.baseline_reset);
}

struct StormDetectorOptions {
  std::string source{};
  StormThresholds thresholds{};
  bool latitude_scaling = true;
  std::optional<double> geomagnetic_latitude_deg{};  // default: the dipole latitude from the data
  double max_abs_latitude_deg = 50;
  double onset_nt = -10;         // the onset: when ΔH last left this level before the flag
  double quiet_nt = 25;          // |ΔH| below this: the sample teaches the baseline
  double confirm_h = 2;          // the hourly mean below the weak threshold this long makes a storm
  double recovery_hold_h = 6;    // the hourly mean above weak/2 this long ends a storm
  double sc_min_nt = 15;         // a rise of H this large within 5 min, from quiet, is an SC
  double sc_quiet_before_h = 3;  // ... after this long without a disturbed sample
  double sc_max_lead_h = 24;     // an SC this long before the onset belongs to the storm
  double warmup_min = 60;
  double level_tau_days = 2, sq_tau_days = 3;
  // The baseline (level and daily curve) is the expectile of the quiet samples at this fraction: a
  // residual above it pulls with weight 2·e, one below with 2·(1 − e) (0.5: their mean). The ring
  // current only lowers H, so the quiet-day level is the top of the distribution, not its middle.
  double baseline_expectile = 0.5;
  double max_event_days = 4;
};

class StormDetector {
 public:
  explicit StormDetector(StormDetectorOptions options);
  // One sample in time order; z may be NaN (then λ must be configured or scaling is off). NaN X or Y
  // is a gap.
  void push(TimeNs time, double x, double y, double z);
  // Closed events, in order.
  std::optional<StormEvent> pop();
  // The event in progress, once confirmed (confirm_h below the weak threshold).
  const std::optional<StormEvent>& open_event() const { return confirmed_ ? open_ : none_; }

  // Diagnostics of the latest processed sample.
  bool warmed_up() const { return warmed_; }
  double last_delta_h_nt() const { return last_dh_; }  // station nT
  double latitude_scale() const { return scale_; }     // 1/cos λ applied (1 before warm-up)
  double latitude_deg() const { return lat_deg_; }
  std::size_t gaps() const { return gaps_; }
  // No event still to come out of pop(), open (confirmed or not) or to come has its onset before this:
  // an onset is when ΔH last left onset_nt, or the detector's SC up to sc_max_lead_h before it. What a
  // caller keeps for the storms' commencements can be pruned by it (fusion/comparison.cpp).
  TimeNs earliest_onset() const;

 private:
  struct Point {
    TimeNs t;
    double h;
    template <class Archive>
    void serialize(Archive& ar) {
      ar(t, h);
    }
  };
  void process(TimeNs t, double h);
  double sq_at(TimeNs t) const;
  void learn(TimeNs t, double h, double dt_s);
  void close_event(TimeNs t, bool reset);

  StormDetectorOptions o_;
  // The state from here on (but none_, always empty), all of it in serialize() (checkpoints): a new
  // member goes there too.
  // Despiking.
  std::deque<Point> raw_;
  // Warm-up.
  bool warmed_ = false;
  std::vector<double> warm_h_;
  double sum_tan_i_ = 0;
  std::size_t n_tan_i_ = 0;
  TimeNs first_t_ = 0;
  bool have_first_ = false;
  double scale_ = 1, lat_deg_ = 0;
  // Baseline.
  double level_ = 0;
  std::array<double, 48> sq_{};
  std::array<bool, 48> sq_known_{};
  double held_sq_ = 0;
  std::int64_t recentred_day_ = 0;
  TimeNs last_t_ = 0;
  bool have_last_ = false;
  double last_dh_ = 0;
  // Trailing hour of scaled ΔH.
  std::deque<Point> hour_;
  double hour_sum_ = 0;
  // Last hour of H for a baseline reset, and 5 minutes for SC detection.
  std::deque<Point> recent_h_;
  struct ScPoint {
    TimeNs t;
    double h;
    bool quiet;
    template <class Archive>
    void serialize(Archive& ar) {
      ar(t, h, quiet);
    }
  };
  std::deque<ScPoint> sc_window_;                   // ScPoint::quiet: |ΔH| < quiet_nt and no event open
  TimeNs disturbed_before_window_ = INT64_MIN / 2;  // the latest disturbed sample that left it
  std::optional<SuddenCommencement> sc_candidate_;
  double sc_base_h_ = 0;      // H at the candidate's lowest sample
  TimeNs sc_growth_end_ = 0;  // the candidate's amplitude grows until then
  TimeNs last_above_onset_ = 0;
  std::optional<StormEvent> open_;
  std::optional<TimeNs> recovered_since_;
  bool confirmed_ = false;
  TimeNs opened_at_ = 0;
  std::optional<StormEvent> none_;
  std::deque<StormEvent> closed_;
  std::size_t gaps_ = 0;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(raw_, warmed_, warm_h_, sum_tan_i_, n_tan_i_, first_t_, have_first_, scale_, lat_deg_);
    ar(level_, sq_, sq_known_, held_sq_, recentred_day_, last_t_, have_last_, last_dh_);
    ar(hour_, hour_sum_, recent_h_, sc_window_, disturbed_before_window_, sc_candidate_, sc_base_h_,
       sc_growth_end_, last_above_onset_);
    ar(open_, recovered_since_, confirmed_, opened_at_, closed_, gaps_);
  }
};

// Agreement of two streams' events: events whose intervals (onset − tolerance … end, open-ended
// when open) overlap are paired, earliest first.
struct StormMatch {
  std::size_t a = 0, b = 0;
  double onset_difference_s = 0;    // b − a
  double minimum_difference_s = 0;  // b − a
  double delta_h_ratio = 0;         // b / a, of the Dst-equivalent (scaled) minima
  bool same_class = false;
};
struct StormAgreement {
  std::vector<StormMatch> matched;
  std::vector<std::size_t> only_a, only_b;
  double score = 1;  // 2·matched / (events in a + events in b); 1 when both are empty
};
StormAgreement agree(const std::vector<StormEvent>& a, const std::vector<StormEvent>& b,
                     TimeNs tolerance = 6 * 3600 * kNsPerSecond);

}  // namespace moura
