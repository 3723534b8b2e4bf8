// The comparison of MOURA with an observatory (docs/architecture.md §1, issue 4): the one object that both
// `moura compare` (batch) and `moura serve` (live) run. Raw frames in, reference minutes in, streams
// out; pure and deterministic (no I/O, clocks or threads: time comes with the data).
//
//   frame ─► frame check ─► projections p_i (Eq. 18 inverted, coil removed) ──► minute filter (p_i,
//   TMP1, TMP2, accelerometer: INTERMAGNET 91 taps, each channel with its own 90 % rule) ─► MOURA
//   minute ─► aligner (waits up to `horizon_s` for the reference minute) ─► per matched minute:
//     reference X Y Z (station) → box: B_box = Mᵀ·B_ref, M the CONFIGURED box-to-station matrix at
//     the minute's tilt; u_i·B_box per axis; residual r_i = p_i − u_i·B_box (nT) ─► offset drift
//     (axis i, the sensor's minute temperature) · clock offset (station field of the sensors against
//     X, Y, Z) · rotation (B_box from the sensors against B_ref, and gravity from the accelerometer)
//   MOURA minutes (station frame, both sensors) and reference minutes ─► a storm detector and a
//   commencement detector each (a storm's sudden_commencement by storm_commencement(), as `moura storms`).
//
// Why the projections are filtered and not the calibrated vectors: the filter is linear, so the
// minute of p_i carried through U_s⁻¹ and M equals the minute of the vectors when nothing is missing;
// when one axis of a frame is suppressed, the sensor's vector is lost for that frame but the other
// axes' seconds still count. The minute's M comes from the filtered (smoothed) accelerometer.
//
// Contract: push_frame()/reject_line() in the frames' order; push_reference() in any order (late by
// up to the horizon); pop_*() drain the streams (each one enabled in ComparisonOutputs; a stream that is
// enabled must be drained, a disabled one costs nothing). finish() at the end of a batch releases
// what is held. Memory is bounded by the horizon (held minutes) and the estimators' windows, not by
// the campaign; the list of storm events in result() grows by one per storm.
//
// Checkpoints (the live service's restart after kill -9): save_state() gives the whole dynamic state
// as a blob; restore_state() puts it into an object constructed from the same configuration, reference
// source and outputs, which then goes on as the saved one would have, to the bit. The configuration is not
// in the blob (the caller keeps it, and refuses a changed one). Blob: docs/comparison.md, "Checkpoints".
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "core/time.hpp"
#include "fusion/aligner.hpp"
#include "fusion/calibrated_sample.hpp"
#include "fusion/calibrator.hpp"
#include "fusion/clock_offset.hpp"
#include "fusion/clock_offset_seconds.hpp"
#include "fusion/commencement.hpp"
#include "fusion/frame_check.hpp"
#include "fusion/instrument_config.hpp"
#include "fusion/joint_fit.hpp"
#include "fusion/kindex.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/offset_drift.hpp"
#include "fusion/raw_frame.hpp"
#include "fusion/rotation.hpp"
#include "fusion/state_archive.hpp"
#include "fusion/storm_detector.hpp"
#include "fusion/tilt_smoother.hpp"

namespace moura {

// Which streams are queued for pop_*(). Batch runs leave the per-frame and per-minute ones off.
struct ComparisonOutputs {
  bool samples = false;      // CalibratedSample per frame
  bool minutes = false;      // MouraMinute per minute
  bool comparisons = false;  // ComparisonMinute per released minute
  bool offset_drift = true;  // an estimate per axis at the end of each drift block
  bool storms = true;        // StormEvent when an event closes
  // The joint fit of issue 16 (fusion/joint_fit.hpp) on the aligned minutes, in result(); its state is
  // in checkpoints.
  bool joint_fit = false;
  // With joint_fit: a JointFitEstimate (pop_joint_fit()) at the end of each offset-drift block, at most
  // one per hour of data (the fit is not free: ≈ 0.75 s of CPU on a 14-day window). The live service's; with
  // it
  // `[comparison] apply_rotation` applies the adopted rotation to the samples and minutes popped after it.
  bool joint_fit_estimates = false;
  // The clock offset on one-second reference data (fusion/clock_offset_seconds.hpp), fed by
  // push_reference_second(), in result(). Batch only (`moura compare` with a one-second reference; the
  // live service gets reference minutes): not in checkpoints (restore_state() starts it empty).
  bool seconds_clock = false;
};

// The K index of each storm stream (issue 14; fusion/kindex.hpp, docs/activity.md), live: final at each
// interval's end (KFinality::at_interval_end). The live service's, from `[activity]`; off by default.
struct ComparisonKIndex {
  bool enabled = false;
  double k9_nt = 500;            // the station's K9 lower limit (sensors 1 and 2)
  double reference_k9_nt = 500;  // the reference observatory's
  double longitude_deg = 0;      // east, for the local time (the station's; the reference is beside it)
  bool operator==(const ComparisonKIndex&) const = default;
};

// One final K of a stream (pop_kindex()).
struct StreamKInterval {
  std::string source;  // the stream's: "sensor1", "sensor2" or the reference's
  double k9_nt = 0;    // the K9 it was classed with
  KInterval interval;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, StreamKInterval& k) {
  ar(k.source, k.k9_nt, k.interval);
}

// One MOURA minute (INTERMAGNET filter of the frames around it).
struct MouraMinute {
  TimeNs time = 0;
  std::array<double, kAxisCount> projection{};  // p_i (nT), NaN when < 90 % of its weight was present
  std::array<Vector3, 2> b{};                   // sensors 1, 2 in the station frame (nT), configured M
  std::array<Vector3, 2> b_box{};               // sensors 1, 2 in the box frame (nT)
  double tmp1 = 0, tmp2 = 0;                    // °C
  double coverage = 0;                          // least fraction of the filter's weight present, over p_i
  Vector3 down_box{};                           // gravity direction in the box (unit), NaN without tilt
  Eigen::Matrix3d box_to_station = Eigen::Matrix3d::Identity();  // M at this minute (configured)
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, MouraMinute& m) {
  ar(m.time, m.projection, m.b, m.b_box, m.tmp1, m.tmp2, m.coverage, m.down_box, m.box_to_station);
}

struct ReferenceMinute {
  double x = 0, y = 0, z = 0, f = 0;  // north, east, down, total (nT); NaN where absent
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, ReferenceMinute& r) {
  ar(r.x, r.y, r.z, r.f);
}

// One released minute: the MOURA minute, the reference when it came in time, the residuals.
struct ComparisonMinute {
  TimeNs time = 0;
  MouraMinute moura;
  std::optional<ReferenceMinute> reference;
  std::array<double, kAxisCount> reference_projection{};  // u_i · Mᵀ · B_ref (nT)
  std::array<double, kAxisCount> residual{};              // p_i − u_i · Mᵀ · B_ref (nT); NaN unmatched
  std::array<Vector3, 2> station_residual{};              // b_s − B_ref (nT)
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, ComparisonMinute& c) {
  ar(c.time, c.moura, c.reference, c.reference_projection, c.residual, c.station_residual);
}

// Residual statistics over the whole run, before and after the re-estimated coefficient, as sums
// (O(1) memory). "after" subtracts δ·x with δ = new − applied ΔOFFSET (offset_drift.hpp).
struct ResidualSummary {
  std::size_t n = 0;
  double mean_before_nt = 0, rms_before_nt = 0;  // rms: about the mean (the mean is the site's bias)
  double mean_after_nt = 0, rms_after_nt = 0;
};

struct AxisComparison {
  std::string axis;
  double applied_per_c = 0;  // ΔOFFSET the calibrator applied (config)
  double new_per_c = 0;      // the joint fit's when valid, else the regression's, else Eq. 22's, else applied
  std::string new_source;    // "joint_fit", "regression", "eq22" or "applied"
  // new_per_c's 1σ: total = √(statistical² + systematic²). From the joint fit; for the regression its
  // cluster-robust standard error and, systematic, the lab's ΔGAIN σ aliased by |q̄|·GAIN/OFFSET (NaN
  // without the joint fit's minutes for q̄); for eq22 the systematic is +∞ (it takes the site's unknown
  // difference for drift); NaN for applied.
  double new_sigma_per_c = std::numeric_limits<double>::quiet_NaN();
  double new_sigma_statistical_per_c = std::numeric_limits<double>::quiet_NaN();
  double new_sigma_systematic_per_c = std::numeric_limits<double>::quiet_NaN();
  // In words: whether the data tell new_per_c from the applied (lab) value, "cannot be told apart from the
  // lab value here" when |new − applied| < 2σ or σ is not finite (the numbers are kept).
  std::string new_verdict;
  OffsetDriftEstimate estimate;
  ResidualSummary residual;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, Uncertain& u) {
  ar(u.value, u.sigma, u.statistical, u.systematic);
}

// The joint fit's view of one axis at a moment of the live stream (ComparisonOutputs::joint_fit_estimates).
struct JointFitAxisEstimate {
  std::string axis;
  double applied_per_c = 0;
  // As AxisComparison: the joint fit's ΔOFFSET when its sensor's fit is valid, else the regression's,
  // else Eq. 22's, else the applied one; σ as AxisComparison's (the regression: its standard error and the
  // ΔGAIN aliasing; Eq. 22: systematic +∞; applied: NaN).
  double new_per_c = 0;
  std::string source;
  double sigma_per_c = std::numeric_limits<double>::quiet_NaN();
  double sigma_statistical_per_c = std::numeric_limits<double>::quiet_NaN();
  double sigma_systematic_per_c = std::numeric_limits<double>::quiet_NaN();
  // From the joint fit (NaN and "" without a valid fit of the sensor): Eq. 22 on its window, ΔGAIN,
  // the correlation of δO and δG, whether the data separate them, the verdict in words.
  Uncertain eq22_per_c, gain_drift_per_c;
  double offset_gain_correlation = std::numeric_limits<double>::quiet_NaN();
  bool gain_separable = false;
  std::string verdict;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, JointFitAxisEstimate& a) {
  ar(a.axis, a.applied_per_c, a.new_per_c, a.source, a.sigma_per_c, a.sigma_statistical_per_c,
     a.sigma_systematic_per_c, a.eq22_per_c, a.gain_drift_per_c, a.offset_gain_correlation, a.gain_separable,
     a.verdict);
}

// One sensor's rotation from the joint fit at a moment of the live stream.
struct SensorRotationEstimate {
  std::string sensor;  // "sensor1", "sensor2"
  bool valid = false;
  std::string reason;                                        // why not valid
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Identity();      // estimated box → station (polar factor R)
  Eigen::Matrix3d configured = Eigen::Matrix3d::Identity();  // M0 over the window
  std::array<Uncertain, 3> angle_deg{};                      // ω about N, E, D: R·M0ᵀ = exp([ω]×)
  double sigma_total_deg = std::numeric_limits<double>::quiet_NaN();  // √(σn² + σe² + σd²), total 1σ
  Eigen::Matrix3d scale_skew = Eigen::Matrix3d::Zero(), scale_skew_sigma = Eigen::Matrix3d::Zero();
  Uncertain tau_s, clock_s;
  // Adopted: valid and sigma_total_deg ≤ rotation_warn_sigma_deg. Applied: apply_rotation is on and the
  // correction now applied to this sensor's samples is an adopted one (this one or an earlier one);
  // applied_since: the time of the estimate whose correction is applied (0: none).
  bool adopted = false, applied = false;
  TimeNs applied_since = 0;
  std::size_t n = 0, days = 0;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, SensorRotationEstimate& r) {
  ar(r.sensor, r.valid, r.reason, r.matrix, r.configured, r.angle_deg, r.sigma_total_deg, r.scale_skew,
     r.scale_skew_sigma, r.tau_s, r.clock_s, r.adopted, r.applied, r.applied_since, r.n, r.days);
}

// The joint fit as the live stream publishes it (pop_joint_fit()): what the DDS topics and the store keep.
struct JointFitEstimate {
  TimeNs time = 0;  // the start of the drift block that ended it (the data up to there)
  std::array<JointFitAxisEstimate, kAxisCount> axes{};
  std::array<SensorRotationEstimate, 2> rotation{};
  Uncertain clock_s;  // both sensors combined
  std::size_t minutes = 0, disturbed_minutes = 0;
};

// Checkpoints: every field (a new one goes here too).
template <class Archive>
void serialize(Archive& ar, JointFitEstimate& e) {
  ar(e.time, e.axes, e.rotation, e.clock_s, e.minutes, e.disturbed_minutes);
}

// Checkpoints, for the minutes waiting for the joint fit (the window's are written compactly).
template <class Archive>
void serialize(Archive& ar, JointFitMinute& m) {
  ar(m.time, m.projection, m.coil, m.tmp1, m.tmp2, m.down_box, m.box_to_station, m.reference, m.reference_f,
     m.disturbed);
}

struct ClockOffsetSummary {
  bool valid = false;
  std::string reason;
  double offset_s = 0;    // estimated, on the times as corrected by applied_s
  double applied_s = 0;   // subtracted from frame times in this run
  std::string component;  // "x", "y" or "z": the one with the highest peak correlation
  std::array<ClockOffsetResult, 3> per_component{};
};

struct RotationSummary {
  RotationResult estimate;
  Eigen::Matrix3d configured = Eigen::Matrix3d::Identity();  // M, mean over the matched minutes
  double difference_deg = 0;                                 // angle of estimate · configuredᵀ
};

struct StreamStorms {
  std::string source;
  std::vector<StormEvent> events;  // closed and, after finish(), the open one
  double latitude_deg = 0, latitude_scale = 1;
  std::size_t minutes = 0;
};

struct StormAgreementSummary {
  std::string a, b;
  StormAgreement agreement;
};

struct ComparisonResult {
  std::string instrument, reference_source;
  std::uint64_t frames = 0;
  TimeNs first_frame = 0, last_frame = 0;
  std::size_t moura_minutes = 0, reference_minutes = 0;
  AlignerCounts alignment;
  FrameCheckStats frame_check;
  ClockOffsetSummary clock_offset;
  RotationSummary rotation;
  std::array<AxisComparison, kAxisCount> axes;
  std::array<std::array<ResidualSummary, 3>, 2> station_residual{};  // [sensor][n, e, d]
  std::array<StreamStorms, 3> storms;                                // sensor 1, sensor 2, reference
  std::vector<StormAgreementSummary> agreement;                      // 1/2, 1/ref, 2/ref
  // With ComparisonOutputs::joint_fit: the joint fit over its window (the last joint_fit_window_days).
  std::optional<JointFitResult> joint_fit;
  std::size_t joint_fit_storm_minutes = 0;      // minutes the storm events kept out of it
  std::size_t joint_fit_disturbed_minutes = 0;  // minutes of hours with a reference |ΔH| over the threshold
  // With ComparisonOutputs::seconds_clock: the offset on seconds, on the times as corrected by
  // clock_offset.applied_s (as clock_offset.offset_s).
  std::optional<SecondsClockResult> seconds_clock;
};

class Comparison {
 public:
  Comparison(const InstrumentConfig& instrument, const ComparisonConfig& config,
             std::string reference_source = "REF", ComparisonOutputs outputs = {},
             ComparisonKIndex kindex = {});

  // A data line that did not parse (its CRC failed when `crc`).
  void reject_line(bool crc);
  void push_frame(const RawFrame& frame);
  // A reference minute (station frame, nT; NaN where absent), in any order within the horizon.
  void push_reference(TimeNs time, double x, double y, double z, double f);
  // A one-second reference value (station frame, nT; NaN where absent), in time order, for the seconds
  // clock (ComparisonOutputs::seconds_clock; ignored without it). The minutes still come by push_reference().
  void push_reference_second(TimeNs time, double x, double y, double z);
  // The end of a batch: flushes the filter and the aligner, closes nothing that is open (the open
  // storm goes into result() only).
  void finish();

  std::optional<CalibratedSample> pop_sample() { return pop(samples_); }
  std::optional<MouraMinute> pop_minute() { return pop(minutes_); }
  std::optional<ComparisonMinute> pop_comparison() { return pop(comparisons_); }
  std::optional<OffsetDriftEstimate> pop_offset_drift() { return pop(drift_out_); }
  std::optional<StormEvent> pop_storm() { return pop(storm_out_); }
  // ComparisonOutputs::joint_fit_estimates; queued just before the same block's pop_offset_drift() ones.
  std::optional<JointFitEstimate> pop_joint_fit() { return pop(joint_out_); }
  // ComparisonKIndex::enabled: each stream's final K as its interval ends (the first minute at or after
  // the end; the sensors' as their minutes come, the reference's as its minutes are aligned).
  std::optional<StreamKInterval> pop_kindex() { return pop(kindex_out_); }

  ComparisonResult result() const;

  // Called after every Gauss–Newton step of a joint fit (JointFit::result), on the thread that pushes:
  // the service beats its watchdog through a long fit. Not part of the state; changes no output.
  void set_fit_progress(std::function<void()> progress) { fit_progress_ = std::move(progress); }

  // The whole dynamic state (estimators, detectors, filter, held minutes, the joint fit's window,
  // pending pop_*() queues) as a binary blob with a magic and a format version; O(state): for a 14-day
  // state ≈ 330 KB without the joint fit, a few MB with it (docs/comparison.md, "Checkpoints").
  std::string save_state() const;
  // Puts a save_state() blob into this object, which must have been constructed from the same configuration,
  // reference source and outputs. A truncated, corrupt, foreign or other-version blob, or one that
  // does not fit this configuration, gives false and `error`, and leaves the object as it was.
  bool restore_state(std::string_view blob, std::string& error);

  // For tests and the live service's health.
  std::size_t held_minutes() const { return aligner_.held() + aligner_.held_reference(); }
  const FrameCheckStats& frame_check() const { return checker_.stats(); }
  // The storm in progress on stream s (0 sensor 1, 1 sensor 2, 2 the reference), once confirmed;
  // closed ones come out of pop_storm(). For the live service's storm state. Its sudden_commencement, as
  // pop_storm()'s and result()'s, is the stream's commencement detector's by storm_commencement()
  // (fusion/commencement.hpp; from the final commencements so far), else the storm detector's own.
  static constexpr std::size_t kStormStreams = 3;
  const std::optional<StormEvent>& open_storm(std::size_t s) const { return open_[s]; }
  const std::string& storm_source(std::size_t s) const { return storms_[s].source; }
  // The K index of stream s (as open_storm; nothing without ComparisonKIndex::enabled): the running
  // interval's provisional K from the minutes so far (one FMI day fit per call, ≈ 0.3 ms of CPU), the
  // minutes the stream's K index was given, and its K9.
  std::optional<KInterval> kindex_provisional(std::size_t s) const;
  std::uint64_t kindex_minutes(std::size_t s) const { return kindex_minutes_[s]; }
  double kindex_k9_nt(std::size_t s) const;
  const ComparisonKIndex& kindex_config() const { return kindex_config_; }
  // After restore_state(): the checkpoint's K streams were made with another ComparisonKIndex (K9,
  // longitude, on/off), so they were started afresh rather than mix two scales (docs/activity.md).
  bool kindex_restarted() const { return kindex_restarted_; }

 private:
  template <class T>
  static std::optional<T> pop(std::deque<T>& q) {
    if (q.empty()) return std::nullopt;
    T v = std::move(q.front());
    q.pop_front();
    return v;
  }
  void drain_filter();
  void on_minute(const MinuteValue& m);
  void drain_aligner();
  void on_aligned(AlignedMinute<MouraMinute, ReferenceMinute>& a);
  void drain_storms(int stream);
  void push_commencement(std::size_t s, TimeNs time, double x, double y);
  std::vector<Commencement> commencements_of(std::size_t s) const;
  void refresh_open(std::size_t s);
  void push_joint_fit(const ComparisonMinute& c);
  void release_joint_fit(bool all);
  bool in_storm(TimeNs t) const;
  double new_coefficient(int axis, std::string* source, const JointFitResult* joint) const;
  // The σ (statistical, systematic) of a fallback's new_per_c (source "regression" or "eq22"), and the words.
  void fallback_sigma(int axis, const std::string& source, const OffsetDriftEstimate& e, double& statistical,
                      double& systematic) const;
  void push_joint_estimate(TimeNs block_start);
  void correct(CalibratedSample& s) const;
  void correct(MouraMinute& m) const;
  template <class Archive>
  void serialize_joint(Archive& ar);
  void push_kindex(std::size_t s, TimeNs time, double x, double y);
  template <class Archive>
  void serialize_kindex(Archive& ar);

  // Made from the constructor's arguments (not in checkpoints): instrument_, config_,
  // reference_source_, outputs_, the calibrator, axes_, axes_inverse_, acc_to_box_; channels_ is
  // scratch. Everything else is dynamic state, written by serialize() at the end: a new member goes
  // there too.
  InstrumentConfig instrument_;
  ComparisonConfig config_;
  std::string reference_source_;
  ComparisonOutputs outputs_;
  // The correction the minutes held so far were made with: a checkpoint keeps it, so that the frames
  // after a restart are corrected alike.
  TimeNs clock_correction_ns_ = 0;
  FrameChecker checker_;
  Calibrator calibrator_;
  TiltSmoother smoother_;
  std::array<Eigen::Matrix3d, 2> axes_, axes_inverse_;  // U_s, U_s⁻¹
  Eigen::Matrix3d acc_to_box_;
  MinuteFilter filter_;
  MinuteAligner<MouraMinute, ReferenceMinute> aligner_;
  std::vector<OffsetDriftEstimator> drift_;
  std::int64_t drift_block_ = 0;
  bool have_drift_block_ = false;
  std::array<ClockOffsetEstimator, 3> clock_;
  RotationEstimator rotation_;
  Eigen::Matrix3d configured_sum_ = Eigen::Matrix3d::Zero();
  std::size_t configured_n_ = 0;
  std::array<StormDetector, 3> storm_;
  std::array<StreamStorms, 3> storms_;  // events and minutes (source: the constructor's)

  // Residual sums per axis: r, r², x, x², r·x (x the drift regressor).
  struct AxisSums {
    double n = 0, r = 0, rr = 0, x = 0, xx = 0, rx = 0;
    template <class Archive>
    void serialize(Archive& ar) {
      ar(n, r, rr, x, xx, rx);
    }
  };
  std::array<AxisSums, kAxisCount> axis_sums_{};
  // Station residual sums per sensor and component: r, r², a_i = (M·U⁻¹)_ki·x_i, r·a_i, a_i·a_j.
  struct StationSums {
    double n = 0, r = 0, rr = 0;
    std::array<double, 3> a{}, ra{};
    std::array<std::array<double, 3>, 3> aa{};
    template <class Archive>
    void serialize(Archive& ar) {
      ar(n, r, rr, a, ra, aa);
    }
  };
  std::array<std::array<StationSums, 3>, 2> station_sums_{};

  std::uint64_t frames_ = 0;
  TimeNs first_frame_ = 0, last_frame_ = 0;
  std::size_t moura_minutes_ = 0, reference_minutes_ = 0;
  std::array<double, 11> channels_{};  // filter input: p_i, TMP1, TMP2, accelerometer

  std::deque<CalibratedSample> samples_;
  std::deque<MouraMinute> minutes_;
  std::deque<ComparisonMinute> comparisons_;
  std::deque<OffsetDriftEstimate> drift_out_;
  std::deque<StormEvent> storm_out_;

  // The joint fit (outputs_.joint_fit; not in checkpoints, see ComparisonOutputs). Minutes wait in
  // joint_pending_ for kJointFitHold so that a storm confirmed after its onset still gates them.
  std::optional<JointFit> joint_;
  std::function<void()> fit_progress_;
  std::deque<JointFitMinute> joint_pending_;
  std::deque<std::pair<TimeNs, std::array<double, kAxisCount>>> coil_;  // commanded coil per minute
  std::deque<std::int64_t> disturbed_hours_;  // hours with |ΔH_ref| over the threshold
  std::size_t joint_storm_minutes_ = 0, joint_disturbed_minutes_ = 0;
  // The estimate stream (outputs_.joint_fit_estimates): the hour of the last fit, the queue, and the
  // station-frame correction applied to sensor s's popped samples and minutes (apply_rotation) with the
  // time of the estimate it came from (0: none yet).
  std::int64_t joint_fit_hour_ = std::numeric_limits<std::int64_t>::min();
  std::deque<JointFitEstimate> joint_out_;
  std::array<Eigen::Matrix3d, 2> correction_{Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity()};
  std::array<TimeNs, 2> correction_since_{0, 0};

  // The seconds clock (outputs_.seconds_clock; not in checkpoints, see ComparisonOutputs): the frames'
  // projections and accelerometer reduced to whole seconds, then each sensor's station field.
  std::optional<SecondReducer> seconds_;
  std::optional<SecondsClockEstimator> seconds_clock_;
  std::vector<double> second_channels_;  // scratch
  void drain_seconds();

  // The K index per storm stream (kindex_config_.enabled; in checkpoints with the settings it was made
  // with): sensor 1, sensor 2, the reference; the minutes each was given; the finals not popped yet.
  ComparisonKIndex kindex_config_;
  std::vector<KIndex> kindex_;
  std::array<std::uint64_t, 3> kindex_minutes_{};
  std::deque<StreamKInterval> kindex_out_;
  bool kindex_restarted_ = false;  // not state: what the last restore_state() did

  // Sudden commencements per storm stream (issue 14; fusion/commencement.hpp), in checkpoints: the
  // detector fed as `moura storms` feeds it (H = √(X²+Y²) of the stream's minutes, the storm detector's
  // Dst-equivalent ΔH once warmed up), and the typed ones it gave that a storm open or to come may
  // still take (those before the storm detector's earliest_onset() − kStormCommencementLead are
  // dropped: ≈ the last 24 h of quiet time, more while a storm is brewing or open). open_ is each
  // stream's open storm with its commencement attached: not state, made again after a restore.
  std::array<CommencementDetector, 3> commencement_;
  std::array<std::deque<Commencement>, 3> commencements_;
  std::array<std::optional<StormEvent>, 3> open_;

  friend class cereal::access;
  template <class Archive>
  void serialize(Archive& ar) {
    ar(clock_correction_ns_, checker_, smoother_, filter_, aligner_);
    state::fixed_size(ar, drift_, "offset-drift estimators");
    ar(drift_block_, have_drift_block_, clock_, rotation_, configured_sum_, configured_n_, storm_);
    for (StreamStorms& s : storms_)
      ar(s.events, s.minutes);
    ar(axis_sums_, station_sums_, frames_, first_frame_, last_frame_, moura_minutes_, reference_minutes_);
    ar(samples_, minutes_, comparisons_, drift_out_, storm_out_);
    serialize_joint(ar);
    serialize_kindex(ar);
    // Format 4 extended in place (the K index's version, not released yet): the commencements.
    ar(commencement_, commencements_);
  }
};

}  // namespace moura
