// Checkpoints of the whole comparison (Comparison::save_state / restore_state, the live service's
// restart after kill -9). A simulated campaign with everything that holds state (a storm, transmission
// errors and damaged lines, a temperature swing that makes the estimates valid, references 90 minutes
// late and one block of them 13 h late and backwards) runs through A uninterrupted, and through B,
// whose state is saved again and again and restored into a freshly constructed object that goes on:
// every popped output and the result must be the same to the bit. Damaged blobs are refused and
// leave the object as it was.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "fusion/comparison.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/raw_frame.hpp"
#include "fusion/simulator.hpp"
#include "fusion/synthetic_field.hpp"
#include "instrument_fixture.hpp"

namespace moura {
namespace {

constexpr TimeNs kStart = 1361404800LL * kNsPerSecond;  // 2013-02-21
constexpr TimeNs kHour = 3600 * kNsPerSecond;
constexpr TimeNs kMinute = kNsPerMinute;
constexpr std::array<double, kAxisCount> kDeltaOffset{+0.0010, -0.0008, +0.0015, -0.0012, +0.0020, +0.0050};
constexpr double kClockOffsetS = 3;  // MOURA's stamps ahead; the config corrects them

// Every field of the outputs, doubles as their bit patterns (so NaN equals NaN, and 0 is not −0):
// two runs agree when their lists are equal. Written field by field, apart from the serialize()
// functions, so that a field those forget shows up here.
class Fields {
 public:
  struct Value {
    const char* name;
    std::uint64_t bits;
    bool is_double;
  };

  void clear() {
    values_.clear();
    texts_.clear();
  }
  std::size_t size() const { return values_.size() + texts_.size(); }

  void add(const char* name, double v) { values_.push_back({name, std::bit_cast<std::uint64_t>(v), true}); }
  template <class T>
  requires(std::is_integral_v<T> || std::is_enum_v<T>) void add(const char* name, T v) {
    values_.push_back({name, static_cast<std::uint64_t>(v), false});
  }
  void add(const char* name, const std::string& v) { texts_.emplace_back(name, v); }
  template <class T, std::size_t N>
  void add(const char* name, const std::array<T, N>& a) {
    for (const T& x : a)
      add(name, x);
  }
  template <class T>
  void add(const char* name, const std::vector<T>& v) {
    add(name, v.size());
    for (const T& x : v)
      add(name, x);
  }
  template <class T>
  void add(const char* name, const std::optional<T>& o) {
    add(name, o.has_value());
    if (o) add(name, *o);
  }
  template <class Derived>
  void add(const char* name, const Eigen::MatrixBase<Derived>& m) {
    for (Eigen::Index i = 0; i < m.size(); ++i)
      add(name, m(i / m.cols(), i % m.cols()));
  }

  void add(const char*, const CalibratedSample& s) {
    add("sample.time", s.time), add("sample.seq", s.seq), add("sample.b", s.b);
    add("sample.gradient", s.gradient), add("sample.h1", s.h1), add("sample.f1", s.f1);
    add("sample.h2", s.h2), add("sample.f2", s.f2), add("sample.tmp1", s.tmp1), add("sample.tmp2", s.tmp2);
    add("sample.alpha", s.alpha_deg), add("sample.beta", s.beta_deg), add("sample.g", s.g);
    add("sample.flags", s.flags);
  }
  void add(const char*, const MouraMinute& m) {
    add("minute.time", m.time), add("minute.projection", m.projection), add("minute.b", m.b);
    add("minute.b_box", m.b_box), add("minute.tmp1", m.tmp1), add("minute.tmp2", m.tmp2);
    add("minute.coverage", m.coverage), add("minute.down_box", m.down_box);
    add("minute.box_to_station", m.box_to_station);
  }
  void add(const char*, const ReferenceMinute& r) {
    add("reference.x", r.x), add("reference.y", r.y), add("reference.z", r.z), add("reference.f", r.f);
  }
  void add(const char*, const ComparisonMinute& c) {
    add("comparison.time", c.time), add("comparison.moura", c.moura);
    add("comparison.reference", c.reference), add("comparison.reference_projection", c.reference_projection);
    add("comparison.residual", c.residual), add("comparison.station_residual", c.station_residual);
  }
  void add(const char*, const OffsetDriftEstimate& e) {
    add("estimate.axis", e.axis), add("estimate.time", e.time);
    const Eq22Estimate& q = e.eq22;
    add("eq22.valid", q.valid), add("eq22.reason", q.reason), add("eq22.per_c", q.per_c);
    add("eq22.ppm_per_c", q.ppm_per_c), add("eq22.mean_difference", q.mean_difference_nt);
    add("eq22.temperature", q.temperature_c), add("eq22.n", q.n);
    const RegressionEstimate& g = e.regression;
    add("regression.valid", g.valid), add("regression.reason", g.reason), add("regression.per_c", g.per_c);
    add("regression.ppm_per_c", g.ppm_per_c), add("regression.stderr_per_c", g.stderr_per_c);
    add("regression.stderr_ppm_per_c", g.stderr_ppm_per_c), add("regression.bias", g.bias_nt);
    add("regression.stderr_bias", g.stderr_bias_nt), add("regression.span", g.temperature_span_c);
    add("regression.t_min", g.temperature_min_c), add("regression.t_max", g.temperature_max_c);
    add("regression.n", g.n), add("regression.stderr_iid", g.stderr_iid_per_c);
    add("regression.clusters", g.clusters), add("regression.rms_before", g.residual_rms_before_nt);
    add("regression.rms_after", g.residual_rms_after_nt);
  }
  void add(const char*, const SuddenCommencement& c) {
    add("sc.time", c.time), add("sc.amplitude", c.amplitude_nt);
  }
  void add(const char*, const StormEvent& e) {
    add("storm.source", e.source), add("storm.onset", e.onset), add("storm.minimum_time", e.minimum_time);
    add("storm.delta_h", e.delta_h_nt), add("storm.delta_h_scaled", e.delta_h_scaled_nt);
    add("storm.delta_h_1min", e.delta_h_min_1min_nt);
    add("storm.delta_h_1min_time", e.delta_h_min_1min_time), add("storm.class", e.storm_class);
    add("storm.end", e.end), add("storm.sc", e.sudden_commencement), add("storm.reset", e.baseline_reset);
  }
  void add(const char*, const ResidualSummary& r) {
    add("residual.n", r.n), add("residual.mean_before", r.mean_before_nt);
    add("residual.rms_before", r.rms_before_nt), add("residual.mean_after", r.mean_after_nt);
    add("residual.rms_after", r.rms_after_nt);
  }
  void add(const char*, const ClockOffsetResult& c) {
    add("clock.valid", c.valid), add("clock.reason", c.reason), add("clock.offset", c.offset_s);
    add("clock.peak_lag", c.peak_lag), add("clock.sub_sample", c.sub_sample);
    add("clock.peak_correlation", c.peak_correlation), add("clock.n", c.n);
    add("clock.correlation", c.correlation);
  }
  void add(const char*, const StreamStorms& s) {
    add("streams.source", s.source), add("streams.events", s.events);
    add("streams.latitude", s.latitude_deg), add("streams.latitude_scale", s.latitude_scale);
    add("streams.minutes", s.minutes);
  }
  void add(const char*, const StormMatch& m) {
    add("match.a", m.a), add("match.b", m.b), add("match.onset", m.onset_difference_s);
    add("match.minimum", m.minimum_difference_s), add("match.ratio", m.delta_h_ratio);
    add("match.same_class", m.same_class);
  }
  void add(const char*, const StormAgreementSummary& g) {
    add("agreement.a", g.a), add("agreement.b", g.b), add("agreement.matched", g.agreement.matched);
    add("agreement.only_a", g.agreement.only_a), add("agreement.only_b", g.agreement.only_b);
    add("agreement.score", g.agreement.score);
  }
  void add(const char*, const ComparisonResult& r) {
    add("result.instrument", r.instrument), add("result.reference_source", r.reference_source);
    add("result.frames", r.frames), add("result.first_frame", r.first_frame);
    add("result.last_frame", r.last_frame), add("result.moura_minutes", r.moura_minutes);
    add("result.reference_minutes", r.reference_minutes);
    const AlignerCounts& a = r.alignment;
    add("aligner.matched", a.matched), add("aligner.unmatched", a.unmatched);
    add("aligner.late", a.late_reference), add("aligner.early", a.early_reference);
    add("aligner.duplicate", a.duplicate), add("aligner.out_of_order", a.out_of_order);
    add("frame_check", r.frame_check);
    const ClockOffsetSummary& co = r.clock_offset;
    add("clock_summary.valid", co.valid), add("clock_summary.reason", co.reason);
    add("clock_summary.offset", co.offset_s), add("clock_summary.applied", co.applied_s);
    add("clock_summary.component", co.component), add("clock_summary.per_component", co.per_component);
    const RotationResult& ro = r.rotation.estimate;
    add("rotation.valid", ro.valid), add("rotation.reason", ro.reason);
    add("rotation.matrix", ro.box_to_station), add("rotation.roll", ro.roll_deg);
    add("rotation.pitch", ro.pitch_deg), add("rotation.yaw", ro.yaw_deg), add("rotation.sigma", ro.sigma_deg);
    add("rotation.covariance", ro.covariance_rad2), add("rotation.rms", ro.residual_rms_nt);
    add("rotation.field_sigma", ro.field_sigma_nt), add("rotation.gravity", ro.used_gravity);
    add("rotation.ill", ro.ill_conditioned), add("rotation.warning", ro.warning), add("rotation.n", ro.n);
    add("rotation.configured", r.rotation.configured), add("rotation.difference", r.rotation.difference_deg);
    for (const AxisComparison& x : r.axes) {
      add("axis.axis", x.axis), add("axis.applied", x.applied_per_c), add("axis.new", x.new_per_c);
      add("axis.source", x.new_source), add("axis.estimate", x.estimate), add("axis.residual", x.residual);
    }
    add("result.station_residual", r.station_residual);
    add("result.storms", r.storms), add("result.agreement", r.agreement);
    add("result.joint_fit", r.joint_fit), add("result.joint_storm", r.joint_fit_storm_minutes);
    add("result.joint_disturbed", r.joint_fit_disturbed_minutes);
    for (const AxisComparison& x : r.axes) {
      add("axis.sigma", x.new_sigma_per_c), add("axis.statistical", x.new_sigma_statistical_per_c);
      add("axis.systematic", x.new_sigma_systematic_per_c);
    }
  }
  void add(const char*, const Uncertain& u) {
    add("uncertain.value", u.value), add("uncertain.sigma", u.sigma);
    add("uncertain.statistical", u.statistical), add("uncertain.systematic", u.systematic);
  }
  void add(const char*, const JointFitAxisEstimate& a) {
    add("joint_axis.axis", a.axis), add("joint_axis.applied", a.applied_per_c),
        add("joint_axis.new", a.new_per_c);
    add("joint_axis.source", a.source), add("joint_axis.sigma", a.sigma_per_c);
    add("joint_axis.statistical", a.sigma_statistical_per_c),
        add("joint_axis.systematic", a.sigma_systematic_per_c);
    add("joint_axis.eq22", a.eq22_per_c), add("joint_axis.gain", a.gain_drift_per_c);
    add("joint_axis.correlation", a.offset_gain_correlation), add("joint_axis.separable", a.gain_separable);
    add("joint_axis.verdict", a.verdict);
  }
  void add(const char*, const SensorRotationEstimate& r) {
    add("rotation_estimate.sensor", r.sensor), add("rotation_estimate.valid", r.valid);
    add("rotation_estimate.reason", r.reason), add("rotation_estimate.matrix", r.matrix);
    add("rotation_estimate.configured", r.configured), add("rotation_estimate.angle", r.angle_deg);
    add("rotation_estimate.total", r.sigma_total_deg), add("rotation_estimate.scale_skew", r.scale_skew);
    add("rotation_estimate.scale_skew_sigma", r.scale_skew_sigma), add("rotation_estimate.tau", r.tau_s);
    add("rotation_estimate.clock", r.clock_s), add("rotation_estimate.adopted", r.adopted);
    add("rotation_estimate.applied", r.applied), add("rotation_estimate.since", r.applied_since);
    add("rotation_estimate.n", r.n), add("rotation_estimate.days", r.days);
  }
  void add(const char*, const JointFitEstimate& e) {
    add("joint_estimate.time", e.time), add("joint_estimate.axes", e.axes);
    add("joint_estimate.rotation", e.rotation), add("joint_estimate.clock", e.clock_s);
    add("joint_estimate.minutes", e.minutes), add("joint_estimate.disturbed", e.disturbed_minutes);
  }
  // The joint fit's result: every number it reports (its covariances included).
  void add(const char*, const JointFitAxisResult& a) {
    add("jf_axis.axis", a.axis), add("jf_axis.bias", a.bias_nt), add("jf_axis.offset", a.offset_drift_per_c);
    add("jf_axis.gain", a.gain_drift_per_c), add("jf_axis.thermal", a.thermal_nt_per_c);
    add("jf_axis.coil", a.coil_constant_per_c), add("jf_axis.correlation", a.offset_gain_correlation);
    add("jf_axis.separable", a.gain_separable), add("jf_axis.verdict", a.verdict),
        add("jf_axis.eq22", a.eq22_per_c);
    add("jf_axis.mean_projection", a.mean_projection_nt), add("jf_axis.scale", a.scale_nt);
    add("jf_axis.rms_before", a.rms_before_nt), add("jf_axis.rms_after", a.rms_after_nt),
        add("jf_axis.n", a.n);
  }
  void add(const char*, const JointFitSensorResult& r) {
    add("jf.valid", r.valid), add("jf.reason", r.reason), add("jf.axes", r.axes);
    add("jf.configured", r.configured), add("jf.response", r.response), add("jf.rotation", r.rotation);
    add("jf.symmetric", r.symmetric), add("jf.scale_skew", r.scale_skew),
        add("jf.scale_skew_sigma", r.scale_skew_sigma);
    add("jf.angle", r.angle_deg), add("jf.angle_covariance", r.angle_covariance_rad2);
    add("jf.difference", r.rotation_difference_deg), add("jf.tau", r.tau_s), add("jf.clock", r.clock_s);
    add("jf.gravity_sigma", r.gravity_sigma_deg), add("jf.used_gravity", r.used_gravity);
    add("jf.scalar_valid", r.scalar.valid), add("jf.scalar_n", r.scalar.n);
    add("jf.scalar_rms_before", r.scalar.rms_before_nt), add("jf.scalar_rms_after", r.scalar.rms_after_nt);
    add("jf.t_mean", r.temperature_mean_c), add("jf.span", r.temperature_span_c), add("jf.n", r.n);
    add("jf.days", r.days), add("jf.gated", r.gated_minutes), add("jf.tmp_spikes", r.tmp_spikes);
    add("jf.gravity_spikes", r.gravity_spikes), add("jf.iterations", r.iterations),
        add("jf.converged", r.converged);
    add("jf.notes", r.notes), add("jf.covariance", r.covariance);
    add("jf.covariance_statistical", r.covariance_statistical),
        add("jf.covariance_systematic", r.covariance_systematic);
  }
  void add(const char*, const JointFitResult& r) {
    add("joint_fit.sensor", r.sensor), add("joint_fit.clock", r.clock_s), add("joint_fit.minutes", r.minutes);
    add("joint_fit.disturbed", r.disturbed_minutes);
    const ClockCombination& c = r.clock_combination;
    add("clock.combined", c.combined), add("clock.difference", c.difference_s),
        add("clock.weights", c.weights);
    add("clock.gls_weight", c.gls_weight_2), add("clock.correlation", c.correlation);
    add("clock.between", c.between_sensor_s), add("clock.note", c.note);
  }
  void add(const char*, const FrameCheckStats& s) {
    add("check.lines", s.lines), add("check.malformed", s.malformed), add("check.crc", s.crc);
    add("check.repeat", s.repeat), add("check.backwards", s.time_backwards), add("check.gaps", s.gaps);
    add("check.missing", s.frames_missing), add("check.frames", s.frames), add("check.axis", s.axis);
  }

  friend ::testing::AssertionResult same(const Fields& a, const Fields& b) {
    const std::size_t n = std::min(a.values_.size(), b.values_.size());
    for (std::size_t i = 0; i < n; ++i) {
      const Value &x = a.values_[i], &y = b.values_[i];
      if (x.name == y.name && x.bits == y.bits) continue;
      auto f = ::testing::AssertionFailure() << "value #" << i << " " << x.name << " / " << y.name << ": ";
      if (x.is_double && y.is_double)
        return f << std::bit_cast<double>(x.bits) << " vs " << std::bit_cast<double>(y.bits);
      return f << x.bits << " vs " << y.bits;
    }
    if (a.values_.size() != b.values_.size())
      return ::testing::AssertionFailure() << a.values_.size() << " values vs " << b.values_.size();
    if (a.texts_ != b.texts_) return ::testing::AssertionFailure() << "the texts differ";
    return ::testing::AssertionSuccess();
  }

 private:
  std::vector<Value> values_;
  std::vector<std::pair<const char*, std::string>> texts_;
};

// What the comparison is fed: a frame, a line that did not parse, a reference minute.
struct Input {
  enum class Kind { frame, bad_line, reference } kind = Kind::frame;
  RawFrame frame{};
  bool crc = false;
  TimeNs time = 0;
  double x = 0, y = 0, z = 0;
};

void apply(Comparison& c, const Input& in) {
  switch (in.kind) {
    case Input::Kind::frame:
      c.push_frame(in.frame);
      break;
    case Input::Kind::bad_line:
      c.reject_line(in.crc);
      break;
    case Input::Kind::reference:
      c.push_reference(in.time, in.x, in.y, in.z, std::nan(""));
      break;
  }
}

test::ScienceConfig campaign_config() {
  test::ScienceConfig cfg;
  cfg.instrument = test::paper_instrument();
  cfg.instrument.tilt.smoothing_s = 300;
  cfg.simulator.temperature.mean_c = 5;
  cfg.simulator.temperature.amplitude_c = 5;
  cfg.simulator.frame_crc_error_rate = 2e-4;
  cfg.simulator.frame_repeat_rate = 2e-4;
  cfg.simulator.frame_loss_rate = 2e-4;
  cfg.comparison.clock_offset_s = kClockOffsetS;
  return cfg;
}

constexpr ComparisonOutputs kAllOutputs{
    .samples = true, .minutes = true, .comparisons = true, .offset_drift = true, .storms = true};
// What the live service runs: the joint fit and its estimate stream as well.
constexpr ComparisonOutputs kLiveOutputs{.samples = true,
                                         .minutes = true,
                                         .comparisons = true,
                                         .offset_drift = true,
                                         .storms = true,
                                         .joint_fit = true,
                                         .joint_fit_estimates = true};

// The campaign, an hour of inputs at a time: 1 Hz frames of a synthetic field with a storm through a
// "true" instrument whose ΔOFFSET differs from the calibration's; the observatory's minutes (the same
// field less a crustal bias, through the INTERMAGNET filter) 90 minutes late, those of
// [late_from, late_to) released together at late_release, newest first; every 997th twice.
class Feed {
 public:
  TimeNs late_from = 0, late_to = 0, late_release = 0;

  explicit Feed(const test::ScienceConfig& cfg, std::vector<SyntheticStorm> storms = {})
      : simulator_(truth(cfg), cfg.simulator), field_(field_options(std::move(storms))), observatory_(3) {}

  // The inputs of hour h (in order from 0).
  std::vector<Input> hour(int h) {
    std::vector<Input> out;
    for (const FieldSample& s : field_.generate(kStart + h * kHour, kNsPerSecond, 3600)) {
      observatory_.push(s.time, std::array<double, 3>{s.x - 12, s.y + 7, s.z - 25});
      while (auto m = observatory_.pop())
        hold(*m);
      release(s.time, out);
      SimulatedFrame f = simulator_.next(s.time, {s.x, s.y, s.z});
      if (f.lost) continue;
      f.frame.time += static_cast<TimeNs>(kClockOffsetS * 1e9);
      Input in;
      if (f.crc_damaged) {
        in.kind = Input::Kind::bad_line;
        in.crc = true;
      } else {
        in.frame = f.frame;
      }
      out.push_back(in);
      if (f.repeated && !f.crc_damaged) out.push_back(in);
      if (++frames_ % 50021 == 0) out.push_back(Input{.kind = Input::Kind::bad_line, .crc = false});
    }
    return out;
  }
  // The end: the observatory's last minutes and everything still held back.
  std::vector<Input> rest() {
    std::vector<Input> out;
    observatory_.finish();
    while (auto m = observatory_.pop())
      hold(*m);
    release(std::numeric_limits<TimeNs>::max(), out);
    return out;
  }

 private:
  static InstrumentConfig truth(const test::ScienceConfig& cfg) {
    InstrumentConfig t = cfg.instrument;
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i)
      t.sensor[i / 3].axis[i % 3].offset_drift_per_c += kDeltaOffset[i];
    return t;
  }
  static SyntheticFieldOptions field_options(std::vector<SyntheticStorm> storms) {
    SyntheticFieldOptions o;
    o.storms = std::move(storms);
    o.seed = 11;
    return o;
  }
  void hold(const MinuteValue& m) {
    const bool late = m.time >= late_from && m.time < late_to;
    // Distinct keys, newest first within the late block.
    const TimeNs at = late ? late_release + (late_to - m.time) / kMinute : m.time + 90 * kMinute;
    Input in{
        .kind = Input::Kind::reference, .time = m.time, .x = m.value[0], .y = m.value[1], .z = m.value[2]};
    held_.emplace(at, in);
    if (++references_ % 997 == 0) held_.emplace(at, in);
  }
  void release(TimeNs now, std::vector<Input>& out) {
    while (!held_.empty() && held_.begin()->first <= now) {
      out.push_back(held_.begin()->second);
      held_.erase(held_.begin());
    }
  }

  Simulator simulator_;
  SyntheticField field_;
  MinuteFilter observatory_;
  std::multimap<TimeNs, Input> held_;
  std::uint64_t frames_ = 0, references_ = 0;
};

// Pops the streams into `f` (the estimates only with `estimates`, the storms only with `storms`), with
// what the live service reads besides (held minutes, open storms).
std::size_t drain(Comparison& c, Fields& f, std::array<std::size_t, 6>& counts, bool estimates = true,
                  bool storms = true) {
  f.clear();
  while (auto s = c.pop_sample())
    f.add("sample", *s), ++counts[0];
  while (auto m = c.pop_minute())
    f.add("minute", *m), ++counts[1];
  while (auto m = c.pop_comparison())
    f.add("comparison", *m), ++counts[2];
  while (auto e = estimates ? c.pop_offset_drift() : std::nullopt)
    f.add("estimate", *e), ++counts[3];
  while (auto e = storms ? c.pop_storm() : std::nullopt)
    f.add("storm", *e), ++counts[4];
  while (auto e = estimates ? c.pop_joint_fit() : std::nullopt)
    f.add("joint_estimate", *e), ++counts[5];
  f.add("held", c.held_minutes());
  f.add("frame_check", c.frame_check());
  for (std::size_t s = 0; s < Comparison::kStormStreams; ++s)
    f.add("open_storm", c.open_storm(s));
  return f.size();
}

Fields result_fields(const Comparison& c) {
  Fields f;
  f.add("result", c.result());
  return f;
}

// Saves `b`, restores the blob into a fresh object that replaces it; the fresh object saves the same bytes.
void checkpoint(const test::ScienceConfig& cfg, std::unique_ptr<Comparison>& b,
                std::size_t* blob_size = nullptr, const ComparisonOutputs& outputs = kAllOutputs) {
  const std::string blob = b->save_state();
  auto c = std::make_unique<Comparison>(cfg.instrument, cfg.comparison, "SPT", outputs);
  std::string error;
  ASSERT_TRUE(c->restore_state(blob, error)) << error;
  EXPECT_TRUE(error.empty());
  EXPECT_EQ(c->save_state(), blob);
  if (blob_size) *blob_size = blob.size();
  b = std::move(c);
}

TEST(ComparisonState, ACampaignRestoredFromCheckpointsAgainAndAgainGivesTheSameOutputsToTheBit) {
  const test::ScienceConfig cfg = campaign_config();
  constexpr int kDays = 5;
  const TimeNs storm_onset = kStart + 54 * kHour;
  Feed feed(cfg, {{.onset = storm_onset, .sc_amplitude_nt = 25, .delta_h_min_nt = -160}});
  feed.late_from = kStart + 34 * kHour;
  feed.late_to = kStart + 37 * kHour;
  feed.late_release = kStart + 47 * kHour;

  Comparison a(cfg.instrument, cfg.comparison, "SPT", kAllOutputs);
  auto b = std::make_unique<Comparison>(cfg.instrument, cfg.comparison, "SPT", kAllOutputs);
  // Checkpoints at chosen moments (data time), and every 3 h 17 min 29 s besides.
  std::vector<TimeNs> saves{
      kStart + 20 * kMinute + 17 * kNsPerSecond,               // warm-up: the first minutes, no baseline yet
      kStart + 5 * kHour + 17 * kMinute + 31 * kNsPerSecond,   // mid-minute, mid drift block
      kStart + 40 * kHour + 12 * kMinute + 45 * kNsPerSecond,  // 6 h of minutes held for the late block
      storm_onset + 10 * kHour + 31 * kNsPerSecond,            // in the storm, confirmed
  };
  for (TimeNs t = kStart + 3 * kHour + 17 * kMinute + 29 * kNsPerSecond; t < kStart + kDays * 24 * kHour;
       t += 3 * kHour + 17 * kMinute + 29 * kNsPerSecond)
    saves.push_back(t);
  std::sort(saves.begin(), saves.end());
  std::size_t next_save = 0, restores = 0, max_held = 0, largest = 0;
  bool saved_in_storm = false, saved_with_late_block = false;

  Fields fa, fb;
  std::array<std::size_t, 6> counts_a{}, counts_b{};
  std::size_t drains = 0, frames = 0;
  const auto compare_drained = [&](const char* when, bool estimates, bool storms) {
    drain(a, fa, counts_a, estimates, storms);
    drain(*b, fb, counts_b, estimates, storms);
    ++drains;
    const ::testing::AssertionResult r = same(fa, fb);
    EXPECT_TRUE(r) << when << ", drain " << drains;
    return static_cast<bool>(r);
  };
  bool ok = true;
  for (int h = 0; h < kDays * 24 && ok; ++h) {
    for (const Input& in : feed.hour(h)) {
      apply(a, in);
      apply(*b, in);
      if (in.kind != Input::Kind::frame) continue;
      // Outputs are left queued between drains, so that checkpoints catch them pending: every 61
      // frames; the estimates (6 an hour) every 14 213 (≈ 4 h); the storms (3 closing) at the end.
      ++frames;
      if (frames % 61 == 0 && !(ok = compare_drained("in the campaign", frames % 14213 == 0, false))) break;
      if (next_save < saves.size() && in.frame.time >= saves[next_save]) {
        ++next_save;
        EXPECT_GT(b->held_minutes(), 0u) << format_iso8601(in.frame.time);
        max_held = std::max(max_held, b->held_minutes());
        saved_in_storm = saved_in_storm || b->open_storm(0).has_value();
        saved_with_late_block = saved_with_late_block || b->held_minutes() > 5 * 60;
        std::size_t size = 0;
        checkpoint(cfg, b, &size);
        largest = std::max(largest, size);
        ++restores;
      }
    }
  }
  ASSERT_TRUE(ok);
  for (const Input& in : feed.rest()) {
    apply(a, in);
    apply(*b, in);
  }
  checkpoint(cfg, b);  // with the observatory's last minutes pending in the aligner
  a.finish();
  b->finish();
  ASSERT_TRUE(compare_drained("after finish()", true, true));
  EXPECT_TRUE(same(result_fields(a), result_fields(*b)));
  checkpoint(cfg, b);  // after finish(): the result is the same again
  EXPECT_TRUE(same(result_fields(a), result_fields(*b)));

  std::printf(
      "%zu restores (largest blob %zu bytes, up to %zu minutes held); compared %zu samples, %zu minutes, "
      "%zu comparisons, %zu estimates, %zu storms\n",
      restores, largest, max_held, counts_a[0], counts_a[1], counts_a[2], counts_a[3], counts_a[4]);
  EXPECT_EQ(counts_a, counts_b);
  EXPECT_EQ(next_save, saves.size());
  EXPECT_TRUE(saved_in_storm);
  EXPECT_TRUE(saved_with_late_block);
  // The campaign did reach the states it is meant to cover.
  const ComparisonResult r = a.result();
  EXPECT_GT(r.frame_check.crc, 0u);
  EXPECT_GT(r.frame_check.repeat, 0u);
  EXPECT_GT(r.frame_check.malformed, 0u);
  EXPECT_GT(r.frame_check.transmission_errors(5), 0u);
  EXPECT_GT(r.alignment.late_reference, 0u);  // the second of a duplicate, mostly
  EXPECT_GT(counts_a[4], 0u);
  for (const AxisComparison& x : r.axes)
    EXPECT_TRUE(x.estimate.regression.valid) << x.axis << ": " << x.estimate.regression.reason;
  // (The clock offset finds no peak on a synthetic field (comparison_test.cpp); its sums count all the same.)
  EXPECT_GT(r.clock_offset.per_component[0].n, 5000u);
  EXPECT_TRUE(r.rotation.estimate.valid) << r.rotation.estimate.reason;
}

// The joint fit's state through checkpoints (its window, the minutes waiting for the storm gate, the
// commanded coil, the disturbed hours, its counters, the hourly estimate stream and the rotation applied
// to the samples with `apply_rotation`): 3 days and 6 hours, the fit valid from the third day
// (a 3-day window), every estimate adopted (a threshold of 90°: this is a test of the state, not of the
// science). Every popped output, the joint estimates and result().joint_fit the same to the bit.
TEST(ComparisonState, TheJointFitsStateRestoresToTheBit) {
  test::ScienceConfig cfg = campaign_config();
  cfg.comparison.apply_rotation = true;
  cfg.comparison.rotation_warn_sigma_deg = 90;
  cfg.comparison.joint_fit_window_days = 3;
  cfg.comparison.drift_block_s = 6 * 3600;  // an estimate every 6 h: the fits are what this test pays for
  constexpr int kHours = 3 * 24 + 6;
  Feed feed(
      cfg);  // (a storm would keep out a day or two of this short window: ComparisonState above has one)
  Comparison a(cfg.instrument, cfg.comparison, "SPT", kLiveOutputs);
  auto b = std::make_unique<Comparison>(cfg.instrument, cfg.comparison, "SPT", kLiveOutputs);
  const std::vector<TimeNs> saves{
      kStart + 2 * kHour + 31 * kMinute + 7 * kNsPerSecond,    // minutes pending, none in the window yet
      kStart + 41 * kHour + 12 * kMinute + 45 * kNsPerSecond,  // the window half full
      kStart + 72 * kHour + 30 * kMinute +
          3 * kNsPerSecond,  // the window full, the fit valid, no estimate yet
      kStart + 74 * kHour + 17 * kMinute + 29 * kNsPerSecond,  // a rotation applied to the samples
      kStart + 77 * kHour + 59 * kMinute + 59 * kNsPerSecond,
  };
  std::size_t next_save = 0, largest = 0;
  Fields fa, fb;
  std::array<std::size_t, 6> counts_a{}, counts_b{};
  std::size_t frames = 0;
  bool ok = true;
  for (int h = 0; h < kHours && ok; ++h) {
    for (const Input& in : feed.hour(h)) {
      apply(a, in);
      apply(*b, in);
      if (in.kind != Input::Kind::frame) continue;
      ++frames;
      if (frames % 61 == 0) {
        const bool estimates = frames % 5003 == 0;
        drain(a, fa, counts_a, estimates, false);
        drain(*b, fb, counts_b, estimates, false);
        const ::testing::AssertionResult r = same(fa, fb);
        EXPECT_TRUE(r) << "at " << format_iso8601(in.frame.time);
        ok = static_cast<bool>(r);
        if (!ok) break;
      }
      if (next_save < saves.size() && in.frame.time >= saves[next_save]) {
        ++next_save;
        std::size_t size = 0;
        checkpoint(cfg, b, &size, kLiveOutputs);
        largest = std::max(largest, size);
      }
    }
  }
  ASSERT_TRUE(ok);
  EXPECT_EQ(next_save, saves.size());
  EXPECT_TRUE(same(result_fields(a), result_fields(*b)));

  // The last hour by itself: what the stream says, and the samples' rotation against the comparison's
  // (configured-frame) sensors of the same minutes.
  std::vector<JointFitEstimate> estimates;
  std::map<TimeNs, Vector3> published, configured;
  for (const Input& in : feed.hour(kHours)) {
    apply(a, in);
    apply(*b, in);
  }
  checkpoint(cfg, b, nullptr, kLiveOutputs);
  drain(a, fa, counts_a, true, true);
  drain(*b, fb, counts_b, true, true);
  EXPECT_TRUE(same(fa, fb));
  EXPECT_EQ(counts_a, counts_b);
  ASSERT_GE(counts_a[5], static_cast<std::size_t>(kHours / 6 - 1)) << "an estimate each drift block";
  // A minute comes out of push_frame() before an estimate made in the same call: the correction a minute
  // was published with is that of the estimates popped before it.
  std::map<TimeNs, Eigen::Matrix3d> correction_of;
  std::optional<Eigen::Matrix3d> current;  // unknown until an estimate is popped here
  for (int h = kHours + 1; h < kHours + 8; ++h)
    for (const Input& in : feed.hour(h)) {
      apply(a, in);
      while (a.pop_sample()) {
      }
      while (auto m = a.pop_minute()) {
        if (!current) continue;
        published[m->time] = m->b[0];
        correction_of[m->time] = *current;
      }
      while (auto c = a.pop_comparison())
        configured[c->time] = c->moura.b[0];
      while (auto e = a.pop_joint_fit()) {
        estimates.push_back(*e);
        const SensorRotationEstimate& r = e->rotation[0];
        if (r.adopted) current = r.matrix * r.configured.transpose();
      }
      while (a.pop_offset_drift()) {
      }
    }
  ASSERT_FALSE(estimates.empty());
  const JointFitEstimate& last = estimates.back();
  const SensorRotationEstimate& r1 = last.rotation[0];
  ASSERT_TRUE(r1.valid) << r1.reason;
  EXPECT_TRUE(r1.adopted && r1.applied) << r1.sigma_total_deg;
  EXPECT_GT(r1.applied_since, kStart + 3 * 24 * kHour);
  EXPECT_TRUE(std::isfinite(r1.sigma_total_deg) && r1.sigma_total_deg > 0);
  EXPECT_TRUE(std::isfinite(r1.tau_s.sigma) && std::isfinite(r1.clock_s.sigma));
  for (const JointFitAxisEstimate& x : last.axes) {
    EXPECT_EQ(x.source, "joint_fit") << x.axis;
    EXPECT_TRUE(std::isfinite(x.sigma_per_c) && x.sigma_per_c > 0) << x.axis;
    EXPECT_NEAR(x.sigma_per_c, std::hypot(x.sigma_statistical_per_c, x.sigma_systematic_per_c),
                1e-12 + 1e-9 * x.sigma_per_c)
        << x.axis;
    EXPECT_FALSE(x.verdict.empty()) << x.axis;
  }
  // Minutes are published rotated by the adopted R·M0ᵀ in force; the comparison keeps the configured frame.
  std::size_t rotated = 0;
  for (const auto& [t, b_pub] : published) {
    const auto it = configured.find(t);
    if (it == configured.end() || !std::isfinite(b_pub[0])) continue;
    const Eigen::Vector3d expect =
        correction_of.at(t) * Eigen::Vector3d(it->second[0], it->second[1], it->second[2]);
    for (Eigen::Index k = 0; k < 3; ++k)
      EXPECT_NEAR(b_pub[static_cast<std::size_t>(k)], expect(k), 1e-6) << format_iso8601(t);
    ++rotated;
  }
  EXPECT_GT(rotated, 0u);
  std::printf(
      "%zu joint estimates compared; largest blob %zu bytes; %zu minutes checked rotated (|ω| %.4f°)\n",
      counts_a[5], largest, rotated,
      std::sqrt(r1.angle_deg[0].value * r1.angle_deg[0].value +
                r1.angle_deg[1].value * r1.angle_deg[1].value +
                r1.angle_deg[2].value * r1.angle_deg[2].value));
}

// The header's layout (docs/comparison.md, "Checkpoints"), to forge blobs that pass one check and not the
// next.
constexpr std::size_t kHeader = 24;
std::string with_header(std::string_view blob, std::string_view payload, std::uint64_t length) {
  std::string out(blob.substr(0, 12));
  for (int i = 0; i < 8; ++i)
    out.push_back(static_cast<char>((length >> (8 * i)) & 0xff));
  const std::uint32_t crc = crc32_of(payload);
  for (int i = 0; i < 4; ++i)
    out.push_back(static_cast<char>((crc >> (8 * i)) & 0xff));
  return out + std::string(payload);
}

class DamagedCheckpoint : public ::testing::Test {
 protected:
  void SetUp() override {
    // Six hours: every part has state, minutes are held, outputs are queued.
    for (int h = 0; h < 6; ++h)
      for (const Input& in : feed_.hour(h))
        apply(cmp_, in);
    ASSERT_GT(cmp_.held_minutes(), 0u);
    blob_ = cmp_.save_state();
    ASSERT_GT(blob_.size(), kHeader);
  }
  // Refused, saying `why`; the object is as it was.
  void expect_refused(std::string_view blob, const std::string& why, const std::string& what) {
    std::string error;
    EXPECT_FALSE(cmp_.restore_state(blob, error)) << what;
    EXPECT_NE(error.find(why), std::string::npos) << what << ": " << error;
    EXPECT_EQ(cmp_.save_state(), blob_) << what;
  }
  test::ScienceConfig cfg_ = campaign_config();
  Feed feed_{cfg_};
  Comparison cmp_{cfg_.instrument, cfg_.comparison, "SPT", kAllOutputs};
  std::string blob_;
};

TEST_F(DamagedCheckpoint, TruncatedCorruptForeignOrOtherVersionBlobsAreRefusedAndTheObjectGoesOn) {
  expect_refused("", "empty", "empty");
  for (std::size_t n : {std::size_t{3}, std::size_t{8}, kHeader - 1, kHeader, kHeader + 1, blob_.size() / 2,
                        blob_.size() - 1})
    expect_refused(std::string_view(blob_).substr(0, n), "truncated",
                   "the first " + std::to_string(n) + " bytes");
  expect_refused(blob_ + "x", "after its", "a byte appended");

  for (std::size_t at : {kHeader, kHeader + blob_.size() / 3, blob_.size() - 1}) {
    std::string bad = blob_;
    bad[at] = static_cast<char>(bad[at] ^ 0x10);
    expect_refused(bad, "CRC-32", "a bit flipped at " + std::to_string(at));
  }
  std::string bad_crc = blob_;
  bad_crc[20] = static_cast<char>(bad_crc[20] ^ 1);
  expect_refused(bad_crc, "CRC-32", "the CRC damaged");

  expect_refused(std::string("SQLite format 3\0\x10\0\1\1\0\x40\x20\x20", 24) + std::string(1000, '\0'),
                 "not a moura comparison checkpoint", "an SQLite page");
  expect_refused("{\"schema\": \"moura.compare/1\"}", "not a moura comparison checkpoint", "JSON");
  expect_refused(std::string(blob_.size(), '\xa5'), "not a moura comparison checkpoint", "noise");

  // The format version this build writes, from the blob: the one before it and the one after are
  // refused, as are nonsense ones.
  std::uint32_t current = 0;
  for (int i = 0; i < 4; ++i)
    current |= static_cast<std::uint32_t>(static_cast<unsigned char>(blob_[8 + static_cast<std::size_t>(i)]))
               << (8 * i);
  ASSERT_GE(current, 1u);
  for (std::uint32_t version : {0u, current - 1, current + 1, 0x01000000u}) {
    std::string other = blob_;
    for (int i = 0; i < 4; ++i)
      other[8 + static_cast<std::size_t>(i)] = static_cast<char>((version >> (8 * i)) & 0xff);
    expect_refused(other, "version " + std::to_string(version), "version " + std::to_string(version));
  }

  // Forged headers with a matching CRC: a payload cut short, one with bytes beyond the state.
  const std::string_view payload = std::string_view(blob_).substr(kHeader);
  const std::string_view cut = payload.substr(0, payload.size() / 2);
  expect_refused(with_header(blob_, cut, cut.size()), "does not decode", "a payload cut short");
  const std::string longer = std::string(payload) + "more";
  expect_refused(with_header(blob_, longer, longer.size()), "not read to its end", "a payload too long");

  // A checkpoint of another configuration (a narrower clock-offset lag range): it does not fit.
  test::ScienceConfig other_cfg = cfg_;
  other_cfg.comparison.clock_max_lag_min = 10;
  Comparison other(other_cfg.instrument, other_cfg.comparison, "SPT", kAllOutputs);
  Feed other_feed(other_cfg);
  for (const Input& in : other_feed.hour(0))
    apply(other, in);
  expect_refused(other.save_state(), "does not fit this configuration", "another configuration");

  // After all that the object goes on as one restored from the good blob does.
  Comparison restored(cfg_.instrument, cfg_.comparison, "SPT", kAllOutputs);
  std::string error;
  ASSERT_TRUE(restored.restore_state(blob_, error)) << error;
  for (const Input& in : feed_.hour(6)) {
    apply(cmp_, in);
    apply(restored, in);
  }
  Fields f1, f2;
  std::array<std::size_t, 6> n1{}, n2{};
  drain(cmp_, f1, n1);
  drain(restored, f2, n2);
  EXPECT_TRUE(same(f1, f2));
  EXPECT_GT(n1[0], 3000u);
  EXPECT_TRUE(same(result_fields(cmp_), result_fields(restored)));
}

// The figures of docs/comparison.md ("Checkpoints"): a 14-day state (the regression's window full)
// with the live service's streams on and references 90 minutes late.
// With the joint fit (its 14-day window in the blob; the estimate stream off, so the test does not pay
// for 336 fits) the cost of one fit is measured too.
TEST(ComparisonState, FourteenDayStateSizeAndTimes) {
  const test::ScienceConfig cfg = campaign_config();
  Feed feed(cfg);
  ComparisonOutputs outputs = kAllOutputs;
  outputs.joint_fit = true;
  Comparison cmp(cfg.instrument, cfg.comparison, "SPT", outputs);
  Fields f;
  std::array<std::size_t, 6> counts{};
  for (int h = 0; h < 14 * 24; ++h) {
    for (const Input& in : feed.hour(h))
      apply(cmp, in);
    drain(cmp, f, counts);
  }
  using Clock = std::chrono::steady_clock;
  // The repetitions only make the printed times medians (docs/comparison.md quotes the plain build's);
  // each asserts the same of the same state. Under the sanitizers the times are not the product's, and
  // a result() with the joint fit takes about 13 s there: one of each keeps every assertion.
#ifdef MOURA_SANITIZED
  constexpr int kSaves = 1, kFits = 1;
#else
  constexpr int kSaves = 15, kFits = 3;
#endif
  std::string blob;
  std::vector<double> save_ms, restore_ms;
  for (int k = 0; k < kSaves; ++k) {
    const auto t0 = Clock::now();
    blob = cmp.save_state();
    const auto t1 = Clock::now();
    Comparison restored(cfg.instrument, cfg.comparison, "SPT", outputs);
    std::string error;
    const auto t2 = Clock::now();
    ASSERT_TRUE(restored.restore_state(blob, error)) << error;
    const auto t3 = Clock::now();
    save_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    restore_ms.push_back(std::chrono::duration<double, std::milli>(t3 - t2).count());
  }
  std::sort(save_ms.begin(), save_ms.end());
  std::sort(restore_ms.begin(), restore_ms.end());
  std::vector<double> fit_ms, fit_cpu_ms;
  for (int k = 0; k < kFits; ++k) {
    const auto t0 = Clock::now();
    const std::clock_t c0 = std::clock();
    const ComparisonResult r = cmp.result();
    fit_cpu_ms.push_back(1e3 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    fit_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    ASSERT_TRUE(r.joint_fit.has_value());
    EXPECT_TRUE(r.joint_fit->sensor[0].valid) << r.joint_fit->sensor[0].reason;
  }
  std::sort(fit_ms.begin(), fit_ms.end());
  std::sort(fit_cpu_ms.begin(), fit_cpu_ms.end());
  std::printf(
      "14-day state: %zu bytes (%.1f KiB), %zu minutes held; save %.2f ms, restore %.2f ms (median of %zu); "
      "result() with the joint fit %.1f ms, %.1f ms of CPU (median of %zu)\n",
      blob.size(), static_cast<double>(blob.size()) / 1024, cmp.held_minutes(), save_ms[save_ms.size() / 2],
      restore_ms[restore_ms.size() / 2], save_ms.size(), fit_ms[fit_ms.size() / 2],
      fit_cpu_ms[fit_cpu_ms.size() / 2], fit_ms.size());
  EXPECT_LT(blob.size(), 12u << 20);  // bounded by the windows and the horizon, not by the campaign
}

}  // namespace
}  // namespace moura
