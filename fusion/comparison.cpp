#include "fusion/comparison.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <istream>
#include <limits>
#include <numbers>
#include <sstream>
#include <streambuf>
#include <type_traits>
#include <utility>

#include <fmt/format.h>
#include <cereal/archives/portable_binary.hpp>
#include <cereal/types/utility.hpp>

#include "fusion/instrument_model.hpp"
#include "fusion/raw_frame.hpp"

namespace moura {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDeg = std::numbers::pi / 180;
constexpr std::size_t kChannels = 11;  // p_i ×6, TMP1, TMP2, accelerometer ×3
constexpr std::size_t kTmp1 = 6, kTmp2 = 7, kAcc = 8;

StormDetectorOptions storm_options(const ComparisonConfig& c, std::string source) {
  StormDetectorOptions o;
  o.source = std::move(source);
  o.latitude_scaling = c.storm_latitude_scaling;
  o.geomagnetic_latitude_deg = c.storm_geomagnetic_latitude_deg;
  return o;
}

// The three K streams (sensor 1, sensor 2, the reference) of a ComparisonKIndex; none when it is off.
std::vector<KIndex> make_kindex(const ComparisonKIndex& k) {
  std::vector<KIndex> out;
  if (!k.enabled) return out;
  for (std::size_t s = 0; s < 3; ++s) {
    KIndexOptions o;
    o.k9_nt = s == 2 ? k.reference_k9_nt : k.k9_nt;
    o.longitude_deg = k.longitude_deg;
    o.finality = KFinality::at_interval_end;
    out.emplace_back(o);
  }
  return out;
}

ClockOffsetOptions clock_options(const ComparisonConfig& c) {
  ClockOffsetOptions o;
  o.max_lag = c.clock_max_lag_min;
  return o;
}

AxisOffsetModel axis_model(const InstrumentConfig& in, int i) {
  const SensorConfig& s = in.sensor[static_cast<std::size_t>(i / 3)];
  const AxisCalibration& a = s.axis[static_cast<std::size_t>(i % 3)];
  AxisOffsetModel m;
  m.axis = kAxisNames[static_cast<std::size_t>(i)];
  m.gain = a.gain;
  m.gain_drift_per_c = a.gain_drift_per_c;
  m.gain_reference_c = s.gain_reference_temperature_c;
  m.offset_nt = a.offset_nt;
  m.offset_reference_c = s.offset_reference_temperature_c;
  m.applied_offset_drift_per_c = a.offset_drift_per_c;
  return m;
}

// The joint fit's model: the lab values the calibrator applied, and their σ (issue 16).
JointFitModel joint_fit_model(const InstrumentConfig& in, const std::array<Eigen::Matrix3d, 2>& axes) {
  JointFitModel m;
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i) {
    const SensorConfig& s = in.sensor[i / 3];
    const AxisCalibration& a = s.axis[i % 3];
    JointFitAxisModel& j = m.axis[i];
    j.name = std::string(kAxisNames[i]);
    j.gain = a.gain;
    j.gain_drift_per_c = a.gain_drift_per_c;
    j.gain_reference_c = s.gain_reference_temperature_c;
    j.offset_nt = a.offset_nt;
    j.offset_drift_per_c = a.offset_drift_per_c;
    j.offset_reference_c = s.offset_reference_temperature_c;
    j.coil_constant = a.coil_constant;
    j.coil_constant_per_c = a.coil_constant_per_c;
    j.coil_reference_c = s.coil_reference_temperature_c;
  }
  m.axes = axes;
  return m;
}

LabUncertainty lab_uncertainty(const InstrumentConfig& in, const ComparisonConfig& c) {
  LabUncertainty u;
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i) {
    const AxisCalibration& a = in.sensor[i / 3].axis[i % 3];
    u.gain_drift_per_c[i] = a.gain_drift_sigma_per_c;
    u.coil_constant_per_c[i] = a.coil_constant_sigma_per_c;
  }
  u.accelerometer_zero_drift_g_per_c = c.accelerometer_drift_sigma_g_per_c;
  u.accelerometer_reference_c = c.accelerometer_reference_c;
  u.gravity_alignment_deg = c.rotation_gravity_sigma_deg;
  return u;
}

// How long a minute waits before it goes into the joint fit: the storm detector confirms an event
// confirm_h (2 h) after its onset, plus its median's latency.
constexpr TimeNs kJointFitHold = 3 * 3600 * kNsPerSecond;
constexpr TimeNs kJointFitBeforeOnset = 3600 * kNsPerSecond;

OffsetDriftOptions drift_options(const ComparisonConfig& c) {
  OffsetDriftOptions o;
  o.block = ns_from_seconds(c.drift_block_s);
  o.window_blocks = std::max<std::size_t>(
      1, static_cast<std::size_t>(std::llround(c.drift_window_days * 86400 / c.drift_block_s)));
  o.eq22_blocks = std::max<std::size_t>(
      1, static_cast<std::size_t>(std::llround(c.eq22_window_h * 3600 / c.drift_block_s)));
  o.min_span_c = c.drift_min_span_c;
  return o;
}

bool finite(const Vector3& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

Vector3 to_vector3(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

// The mean of the two sensors where both are there, else the one that is.
bool sensor_mean(const std::array<Vector3, 2>& b, Eigen::Vector3d& out) {
  const bool a = finite(b[0]), c = finite(b[1]);
  if (!a && !c) return false;
  out.setZero();
  for (std::size_t s = 0; s < 2; ++s)
    if (finite(b[s])) out += Eigen::Vector3d(b[s][0], b[s][1], b[s][2]);
  out /= (a && c) ? 2.0 : 1.0;
  return true;
}

// Checkpoint blob: a header, then the state as a cereal portable binary archive (little-endian).
//   0  8 bytes  magic "MOURACMP"
//   8  u32      format version: bump it whenever a serialize() changes what it writes
//  12  u64      payload length
//  20  u32      CRC-32 of the payload (crc32_of, raw_frame.hpp)
//  24  payload
// The CRC is there so that a damaged blob is refused before cereal reads a garbage length and
// allocates for it; the length, so that a truncated one says so.
constexpr std::array<char, 8> kStateMagic{'M', 'O', 'U', 'R', 'A', 'C', 'M', 'P'};
// 3: the joint fit's state and estimate stream; 4: the K index streams and, at the end (4 extended in
// place before it was released), the commencement detectors with their kept commencements
constexpr std::uint32_t kStateVersion = 4;
constexpr std::size_t kStateHeader = 24;

void put_le(std::string& out, std::uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i)
    out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

std::uint64_t get_le(std::string_view in, std::size_t at, int bytes) {
  std::uint64_t v = 0;
  for (int i = 0; i < bytes; ++i)
    v |= static_cast<std::uint64_t>(static_cast<unsigned char>(in[at + static_cast<std::size_t>(i)]))
         << (8 * i);
  return v;
}

// Reads a string_view in place (no copy of the payload).
class ViewBuffer : public std::streambuf {
 public:
  explicit ViewBuffer(std::string_view s) {
    char* p = const_cast<char*>(s.data());  // the get area is only read
    setg(p, p, p + s.size());
  }
};

ResidualSummary summary(double n, double r, double rr, double mean_shift, double after_sq) {
  ResidualSummary s;
  s.n = static_cast<std::size_t>(n);
  if (!(n > 0)) return s;
  s.mean_before_nt = r / n;
  s.rms_before_nt = std::sqrt(std::max(0.0, rr / n - s.mean_before_nt * s.mean_before_nt));
  s.mean_after_nt = (r - mean_shift) / n;
  s.rms_after_nt = std::sqrt(std::max(0.0, after_sq / n - s.mean_after_nt * s.mean_after_nt));
  return s;
}

}  // namespace

Comparison::Comparison(const InstrumentConfig& instrument, const ComparisonConfig& config,
                       std::string reference_source, ComparisonOutputs outputs, ComparisonKIndex kindex)
    : instrument_(instrument),
      config_(config),
      reference_source_(std::move(reference_source)),
      outputs_(outputs),
      clock_correction_ns_(ns_from_seconds(config.clock_offset_s)),
      checker_(instrument),
      calibrator_(instrument),
      smoother_(instrument.tilt.mode == TiltConfig::Mode::accelerometer ? instrument.tilt.smoothing_s : 0.0),
      acc_to_box_(to_eigen(instrument.tilt.acc_to_box)),
      filter_(kChannels),
      aligner_(ns_from_seconds(config.horizon_s)),
      clock_{ClockOffsetEstimator(clock_options(config)), ClockOffsetEstimator(clock_options(config)),
             ClockOffsetEstimator(clock_options(config))},
      rotation_(RotationOptions{config.rotation_gravity_sigma_deg, config.rotation_warn_sigma_deg, 30}),
      storm_{StormDetector(storm_options(config, "sensor1")), StormDetector(storm_options(config, "sensor2")),
             StormDetector(storm_options(config, reference_source_))} {
  for (std::size_t s = 0; s < 2; ++s) {
    axes_[s] = sensor_axes(instrument_.sensor[s].geometry);
    axes_inverse_[s] = axes_[s].inverse();
  }
  for (int i = 0; i < kAxisCount; ++i)
    drift_.emplace_back(axis_model(instrument_, i), drift_options(config_));
  storms_[0].source = "sensor1";
  storms_[1].source = "sensor2";
  storms_[2].source = reference_source_;
  kindex_config_ = kindex;
  kindex_ = make_kindex(kindex_config_);
  if (outputs_.seconds_clock) {
    seconds_.emplace(kAxisCount + 3);
    seconds_clock_.emplace();
    second_channels_.assign(kAxisCount + 3, kNaN);
  }
  if (outputs_.joint_fit) {
    JointFitOptions o;
    o.window_days = config_.joint_fit_window_days;
    // A batch run fits a short campaign (1–2 days) too, its σ from hourly blocks (docs/joint_fit.md); the
    // live service's estimates wait for the 3 days of daily clusters.
    if (!outputs_.joint_fit_estimates) o.short_min_days = 1;
    // Under a fitted thermal lag the minutes of 1 Hz frames do not separate ΔGAIN from ΔOFFSET honestly
    // (docs/joint_fit.md, "A thermal lag"): ΔGAIN stays the lab's.
    o.lag_keeps_lab_gain = true;
    joint_.emplace(joint_fit_model(instrument_, axes_), lab_uncertainty(instrument_, config_), o);
  }
}

void Comparison::reject_line(bool crc) {
  checker_.reject_line(crc);
}

void Comparison::push_frame(const RawFrame& frame) {
  RawFrame f = frame;
  f.time -= clock_correction_ns_;  // MOURA's clock ahead by the offset: its stamps are late
  const FrameVerdict v = checker_.push(f);
  if (v.drop != FrameDrop::none) return;
  v.repair(f);  // a TMP, VREG or accelerometer spike replaced by its recent median
  if (frames_ == 0) first_frame_ = f.time;
  last_frame_ = f.time;
  ++frames_;
  if (joint_) {
    // The coil commanded at each minute (the frame nearest the minute's centre opens it).
    const TimeNs minute = floor_div(f.time + kNsPerMinute / 2, kNsPerMinute) * kNsPerMinute;
    if (coil_.empty() || coil_.back().first < minute) coil_.emplace_back(minute, f.coil);
  }
  // The calibrator's tilt reads the smoothed accelerometer (as `moura calibrate` does).
  f.acc = smoother_.push(f.time, f.acc);
  const std::uint32_t unusable = v.suppressed | v.saturated;
  if (outputs_.samples) {
    samples_.push_back(calibrator_.calibrate(f, unusable, v.flags));
    correct(samples_.back());
  }
  const std::array<double, kAxisCount> p = calibrator_.projections(f);
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i)
    channels_[i] = (unusable >> i) & 1u ? kNaN : p[i];
  // A screened TMP frame stays out of the minute's temperature (the 90 % rule as for an axis).
  channels_[kTmp1] = (v.screened >> static_cast<int>(Channel::tmp1)) & 1u ? kNaN : f.tmp1;
  channels_[kTmp2] = (v.screened >> static_cast<int>(Channel::tmp2)) & 1u ? kNaN : f.tmp2;
  for (std::size_t k = 0; k < 3; ++k)
    channels_[kAcc + k] = f.acc[k];
  filter_.push(f.time, channels_);
  drain_filter();
  if (seconds_) {
    for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount) + 3; ++i)
      second_channels_[i] =
          i < static_cast<std::size_t>(kAxisCount) ? channels_[i] : channels_[kAcc + i - kAxisCount];
    seconds_->push(f.time, second_channels_);
    drain_seconds();
  }
}

void Comparison::push_reference_second(TimeNs time, double x, double y, double z) {
  if (seconds_clock_) seconds_clock_->push_reference(time, x, y, z);
}

// Each whole second of the frames: the sensors' station field through the configured M at the second's
// (smoothed) tilt, as on_minute() makes it for a minute.
void Comparison::drain_seconds() {
  SecondReducer::Second sec;
  const InstrumentConfig& in = instrument_;
  const bool fixed =
      in.orientation.kind == OrientationConfig::Kind::matrix || in.tilt.mode == TiltConfig::Mode::fixed;
  while (seconds_->pop(sec)) {
    Eigen::Matrix3d big_m;
    const Vector3 acc{sec.value[kAxisCount], sec.value[kAxisCount + 1], sec.value[kAxisCount + 2]};
    if (fixed) {
      big_m = box_to_station(in.orientation, in.tilt.alpha_deg * kDeg, in.tilt.beta_deg * kDeg);
    } else {
      const Tilt tilt =
          finite(acc) ? tilt_from_accelerometer(in.tilt, acc_to_box_, acc) : Tilt{kNaN, kNaN, kNaN, false};
      if (tilt.valid)
        big_m = box_to_station(in.orientation, tilt.alpha, tilt.beta);
      else
        big_m.setConstant(kNaN);
    }
    std::array<std::array<double, 3>, 2> b{};
    for (std::size_t s = 0; s < 2; ++s) {
      const Eigen::Vector3d p(sec.value[3 * s], sec.value[3 * s + 1], sec.value[3 * s + 2]);
      const Eigen::Vector3d v = big_m * (axes_inverse_[s] * p);  // NaN when an axis has no value
      b[s] = {v.x(), v.y(), v.z()};
    }
    seconds_clock_->push_moura(sec.k, b[0], b[1]);
  }
}

void Comparison::push_reference(TimeNs time, double x, double y, double z, double f) {
  ++reference_minutes_;
  aligner_.push_reference(time, ReferenceMinute{x, y, z, f});
  drain_aligner();
}

void Comparison::drain_filter() {
  while (auto m = filter_.pop())
    on_minute(*m);
}

void Comparison::on_minute(const MinuteValue& v) {
  MouraMinute m;
  m.time = v.time;
  m.coverage = 1;
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i) {
    m.projection[i] = v.value[i];
    m.coverage = std::min(m.coverage, v.weight_present[i]);
  }
  m.tmp1 = v.value[kTmp1];
  m.tmp2 = v.value[kTmp2];
  const Vector3 acc{v.value[kAcc], v.value[kAcc + 1], v.value[kAcc + 2]};
  const Eigen::Vector3d mou = acc_to_box_ * Eigen::Vector3d(acc[0], acc[1], acc[2]);
  // The accelerometer measures the upward specific force (instrument_model.cpp): down is its opposite.
  m.down_box = mou.norm() > 0 ? to_vector3(-mou.normalized()) : Vector3{kNaN, kNaN, kNaN};

  const InstrumentConfig& in = instrument_;
  if (in.orientation.kind == OrientationConfig::Kind::matrix || in.tilt.mode == TiltConfig::Mode::fixed) {
    m.box_to_station = box_to_station(in.orientation, in.tilt.alpha_deg * kDeg, in.tilt.beta_deg * kDeg);
  } else {
    const Tilt tilt =
        finite(acc) ? tilt_from_accelerometer(in.tilt, acc_to_box_, acc) : Tilt{kNaN, kNaN, kNaN, false};
    if (tilt.valid)
      m.box_to_station = box_to_station(in.orientation, tilt.alpha, tilt.beta);
    else
      m.box_to_station.setConstant(kNaN);
  }
  for (std::size_t s = 0; s < 2; ++s) {
    const Eigen::Vector3d p(m.projection[3 * s], m.projection[3 * s + 1], m.projection[3 * s + 2]);
    const Eigen::Vector3d box = axes_inverse_[s] * p;  // NaN when an axis has no minute
    m.b_box[s] = to_vector3(box);
    m.b[s] = to_vector3(m.box_to_station * box);
  }
  ++moura_minutes_;
  for (int s = 0; s < 2; ++s) {
    const Vector3& b = m.b[static_cast<std::size_t>(s)];
    storm_[static_cast<std::size_t>(s)].push(m.time, b[0], b[1], b[2]);
    ++storms_[static_cast<std::size_t>(s)].minutes;
    push_commencement(static_cast<std::size_t>(s), m.time, b[0], b[1]);
    drain_storms(s);
    push_kindex(static_cast<std::size_t>(s), m.time, b[0], b[1]);
  }
  if (outputs_.minutes) {
    minutes_.push_back(m);
    correct(minutes_.back());
  }
  aligner_.push_moura(m.time, std::move(m));
  drain_aligner();
}

void Comparison::drain_aligner() {
  while (auto a = aligner_.pop())
    on_aligned(*a);
}

void Comparison::drain_storms(int stream) {
  const auto s = static_cast<std::size_t>(stream);
  while (auto e = storm_[s].pop()) {
    attach_commencement(*e, commencements_of(s));
    storms_[s].events.push_back(*e);
    if (outputs_.storms) storm_out_.push_back(std::move(*e));
  }
  refresh_open(s);
}

// A stream's minute into its commencement detector, as `moura storms` feeds it (just after the storm
// detector got the same minute); the typed commencements kept while a storm may still take them.
void Comparison::push_commencement(std::size_t s, TimeNs time, double x, double y) {
  const StormDetector& d = storm_[s];
  commencement_[s].push(time, std::hypot(x, y),
                        d.warmed_up() ? d.last_delta_h_nt() * d.latitude_scale() : kNaN);
  while (auto c = commencement_[s].pop())
    commencements_[s].push_back(*c);
  const TimeNs keep_from = d.earliest_onset() - kStormCommencementLead;
  std::erase_if(commencements_[s], [&](const Commencement& c) { return c.time < keep_from; });
}

// The final commencements of stream s so far: the typed ones kept and those waiting for their type.
std::vector<Commencement> Comparison::commencements_of(std::size_t s) const {
  std::vector<Commencement> out(commencements_[s].begin(), commencements_[s].end());
  const std::vector<Commencement> pending = commencement_[s].pending();
  out.insert(out.end(), pending.begin(), pending.end());
  return out;
}

void Comparison::refresh_open(std::size_t s) {
  open_[s] = storm_[s].open_event();
  if (open_[s]) attach_commencement(*open_[s], commencements_of(s));
}

void Comparison::on_aligned(AlignedMinute<MouraMinute, ReferenceMinute>& a) {
  ComparisonMinute c;
  c.time = a.minute;
  c.moura = std::move(a.moura);
  c.reference = a.reference;
  c.reference_projection.fill(kNaN);
  c.residual.fill(kNaN);
  for (auto& r : c.station_residual)
    r = {kNaN, kNaN, kNaN};

  // Offset-drift estimates go out when a block is complete (the estimators close theirs on the
  // first sample of the next one).
  const TimeNs block_ns = drift_options(config_).block;
  const std::int64_t block = floor_div(c.time, block_ns);
  if (have_drift_block_ && block != drift_block_ && joint_ && outputs_.joint_fit_estimates)
    push_joint_estimate(block * block_ns);
  if (have_drift_block_ && block != drift_block_ && outputs_.offset_drift)
    for (const OffsetDriftEstimator& d : drift_)
      drift_out_.push_back(d.result());
  drift_block_ = block;
  have_drift_block_ = true;

  if (c.reference) {
    const ReferenceMinute& r = *c.reference;
    const Eigen::Vector3d ref(r.x, r.y, r.z);
    const MouraMinute& m = c.moura;
    storm_[2].push(c.time, r.x, r.y, r.z);
    ++storms_[2].minutes;
    push_commencement(2, c.time, r.x, r.y);
    drain_storms(2);
    push_kindex(2, c.time, r.x, r.y);

    // The reference in the box frame through the CONFIGURED orientation, then on each axis u_i.
    const Eigen::Matrix3d& big_m = m.box_to_station;
    const Eigen::Vector3d ref_box = big_m.inverse() * ref;
    std::array<double, kAxisCount> x{};
    for (int i = 0; i < kAxisCount; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const std::size_t s = ui / 3;
      const double q = axes_[s].row(static_cast<Eigen::Index>(ui % 3)).dot(ref_box);
      c.reference_projection[ui] = q;
      c.residual[ui] = m.projection[ui] - q;
      const double temp = s == 0 ? m.tmp1 : m.tmp2;
      x[ui] = std::isfinite(temp) ? drift_[ui].regressor(temp) : kNaN;
      if (!std::isfinite(c.residual[ui]) || !std::isfinite(temp)) continue;
      drift_[ui].push(c.time, temp, c.residual[ui]);
      AxisSums& t = axis_sums_[ui];
      t.n += 1, t.r += c.residual[ui], t.rr += c.residual[ui] * c.residual[ui];
      t.x += x[ui], t.xx += x[ui] * x[ui], t.rx += c.residual[ui] * x[ui];
    }
    for (std::size_t s = 0; s < 2; ++s) {
      if (!finite(m.b[s])) continue;
      const Eigen::Matrix3d a_m = big_m * axes_inverse_[s];  // δp (box axes) → δb (station)
      for (std::size_t k = 0; k < 3; ++k) {
        const double rk = m.b[s][k] - ref(static_cast<Eigen::Index>(k));
        c.station_residual[s][k] = rk;
        if (!std::isfinite(rk)) continue;
        StationSums& t = station_sums_[s][k];
        std::array<double, 3> ai{};
        for (std::size_t j = 0; j < 3; ++j)
          ai[j] = a_m(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) * x[3 * s + j];
        if (!std::isfinite(ai[0] + ai[1] + ai[2])) continue;
        t.n += 1, t.r += rk, t.rr += rk * rk;
        for (std::size_t j = 0; j < 3; ++j) {
          t.a[j] += ai[j];
          t.ra[j] += rk * ai[j];
          for (std::size_t l = 0; l < 3; ++l)
            t.aa[j][l] += ai[j] * ai[l];
        }
      }
    }

    Eigen::Vector3d b_station, b_box;
    if (sensor_mean(m.b, b_station))
      for (std::size_t k = 0; k < 3; ++k)
        clock_[k].push(c.time, b_station(static_cast<Eigen::Index>(k)), ref(static_cast<Eigen::Index>(k)));
    if (sensor_mean(m.b_box, b_box) && ref.allFinite()) {
      rotation_.push_field(b_box, ref);
      if (finite(m.down_box))
        rotation_.push_gravity(Eigen::Vector3d(m.down_box[0], m.down_box[1], m.down_box[2]));
      if (big_m.allFinite()) {
        configured_sum_ += big_m;
        ++configured_n_;
      }
    }
    if (joint_) push_joint_fit(c);
  }
  if (outputs_.comparisons) comparisons_.push_back(std::move(c));
}

bool Comparison::in_storm(TimeNs t) const {
  const TimeNs margin = ns_from_seconds(config_.joint_fit_storm_margin_h * 3600);
  const auto inside = [&](const StormEvent& e) {
    return t >= e.onset - kJointFitBeforeOnset && (!e.end || t <= *e.end + margin);
  };
  for (std::size_t s = 0; s < kStormStreams; ++s) {
    for (const StormEvent& e : storms_[s].events)
      if (inside(e)) return true;
    if (const auto& open = storm_[s].open_event(); open && inside(*open)) return true;
  }
  return false;
}

void Comparison::push_joint_fit(const ComparisonMinute& c) {
  const MouraMinute& m = c.moura;
  const ReferenceMinute& r = *c.reference;
  JointFitMinute j;
  j.time = c.time;
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i)
    j.projection[i] = m.projection[i];
  while (!coil_.empty() && coil_.front().first < c.time)
    coil_.pop_front();
  j.coil.fill(0);
  if (!coil_.empty() && coil_.front().first == c.time) j.coil = coil_.front().second;
  j.tmp1 = m.tmp1;
  j.tmp2 = m.tmp2;
  j.down_box = finite(m.down_box) ? Eigen::Vector3d(m.down_box[0], m.down_box[1], m.down_box[2])
                                  : Eigen::Vector3d(kNaN, kNaN, kNaN);
  j.box_to_station = m.box_to_station;
  j.reference = Eigen::Vector3d(r.x, r.y, r.z);
  j.reference_f = r.f;
  // A strongly disturbed hour: the reference's ΔH (station nT, from its quiet baseline) beyond the threshold.
  if (std::abs(storm_[2].last_delta_h_nt()) > config_.joint_fit_disturbed_delta_h_nt) {
    const std::int64_t hour = floor_div(c.time, 3600 * kNsPerSecond);
    if (disturbed_hours_.empty() || disturbed_hours_.back() != hour) disturbed_hours_.push_back(hour);
  }
  joint_pending_.push_back(j);
  release_joint_fit(false);
}

void Comparison::release_joint_fit(bool all) {
  while (!joint_pending_.empty() &&
         (all || joint_pending_.front().time <= joint_pending_.back().time - kJointFitHold)) {
    JointFitMinute& j = joint_pending_.front();
    const std::int64_t hour = floor_div(j.time, 3600 * kNsPerSecond);
    while (!disturbed_hours_.empty() && disturbed_hours_.front() < hour)
      disturbed_hours_.pop_front();
    const bool storm = in_storm(j.time);
    const bool disturbed = !disturbed_hours_.empty() && disturbed_hours_.front() == hour;
    j.disturbed = storm || disturbed;
    joint_storm_minutes_ += storm ? 1 : 0;
    joint_disturbed_minutes_ += !storm && disturbed ? 1 : 0;
    joint_->push(j);
    joint_pending_.pop_front();
  }
}

void Comparison::push_joint_estimate(TimeNs block_start) {
  // At most one fit per hour of data: the fit costs ≈ 0.75 s of CPU on a 14-day window.
  const std::int64_t hour = floor_div(block_start, 3600 * kNsPerSecond);
  if (hour == joint_fit_hour_) return;
  joint_fit_hour_ = hour;
  const JointFitResult r = joint_->result(fit_progress_);
  JointFitEstimate e;
  e.time = block_start;
  e.clock_s = r.clock_s;
  e.minutes = r.minutes;
  e.disturbed_minutes = r.disturbed_minutes;
  for (std::size_t i = 0; i < static_cast<std::size_t>(kAxisCount); ++i) {
    JointFitAxisEstimate& a = e.axes[i];
    a.axis = kAxisNames[i];
    a.applied_per_c = instrument_.sensor[i / 3].axis[i % 3].offset_drift_per_c;
    a.new_per_c = new_coefficient(static_cast<int>(i), &a.source, &r);
    const JointFitSensorResult& sr = r.sensor[i / 3];
    if (a.source == "joint_fit") {
      const Uncertain& u = sr.axes[i % 3].offset_drift_per_c;
      a.sigma_per_c = u.sigma;
      a.sigma_statistical_per_c = u.statistical;
      a.sigma_systematic_per_c = u.systematic;
    } else if (a.source == "regression" || a.source == "eq22") {
      fallback_sigma(static_cast<int>(i), a.source, drift_[i].result(), a.sigma_statistical_per_c,
                     a.sigma_systematic_per_c);
      a.sigma_per_c = std::isfinite(a.sigma_systematic_per_c)
                          ? std::hypot(a.sigma_statistical_per_c, a.sigma_systematic_per_c)
                          : a.sigma_systematic_per_c;
    }
    if (sr.valid) {
      const JointFitAxisResult& j = sr.axes[i % 3];
      a.eq22_per_c = j.eq22_per_c;
      a.gain_drift_per_c = j.gain_drift_per_c;
      a.offset_gain_correlation = j.offset_gain_correlation;
      a.gain_separable = j.gain_separable;
      a.verdict = j.verdict;
    } else {
      a.eq22_per_c = a.gain_drift_per_c = Uncertain{kNaN, kNaN, kNaN, kNaN};
    }
  }
  for (std::size_t k = 0; k < 2; ++k) {
    const JointFitSensorResult& sr = r.sensor[k];
    SensorRotationEstimate& o = e.rotation[k];
    o.sensor = k == 0 ? "sensor1" : "sensor2";
    o.valid = sr.valid;
    o.reason = sr.reason;
    o.n = sr.n;
    o.days = sr.days;
    if (sr.valid) {
      o.matrix = sr.rotation;
      o.configured = sr.configured;
      o.angle_deg = sr.angle_deg;
      o.sigma_total_deg = std::sqrt(sr.angle_deg[0].sigma * sr.angle_deg[0].sigma +
                                    sr.angle_deg[1].sigma * sr.angle_deg[1].sigma +
                                    sr.angle_deg[2].sigma * sr.angle_deg[2].sigma);
      o.scale_skew = sr.scale_skew;
      o.scale_skew_sigma = sr.scale_skew_sigma;
      o.tau_s = sr.tau_s;
      o.clock_s = sr.clock_s;
    } else {
      o.matrix.setConstant(kNaN);
      o.configured.setConstant(kNaN);
      o.angle_deg.fill(Uncertain{kNaN, kNaN, kNaN, kNaN});
      o.scale_skew.setConstant(kNaN);
      o.scale_skew_sigma.setConstant(kNaN);
      o.tau_s = o.clock_s = Uncertain{kNaN, kNaN, kNaN, kNaN};
    }
    // Adopted as `moura compare` adopts the rotation (per sensor here): certain to rotation_warn_sigma_deg.
    o.adopted = sr.valid && o.sigma_total_deg <= config_.rotation_warn_sigma_deg && sr.rotation.allFinite() &&
                sr.configured.allFinite();
    if (o.adopted && config_.apply_rotation) {
      // The station-frame correction exp([ω]×) = R·M0ᵀ, applied to b = M·b_box of the minutes after this.
      correction_[k] = sr.rotation * sr.configured.transpose();
      correction_since_[k] = block_start;
    }
    o.applied = correction_since_[k] != 0;
    o.applied_since = correction_since_[k];
  }
  joint_out_.push_back(std::move(e));
}

namespace {

Vector3 rotated(const Eigen::Matrix3d& c, const Vector3& b) {
  return to_vector3(c * Eigen::Vector3d(b[0], b[1], b[2]));
}

}  // namespace

void Comparison::correct(CalibratedSample& s) const {
  if (correction_since_[0] == 0 && correction_since_[1] == 0) return;
  for (std::size_t k = 0; k < 2; ++k)
    if (correction_since_[k] != 0) s.b[k] = rotated(correction_[k], s.b[k]);
  // What the calibrator derives from b, again (calibrator.cpp).
  const double inv_baseline = 1 / instrument_.gradiometer_baseline_m;
  for (std::size_t k = 0; k < 3; ++k)
    s.gradient[k] = (s.b[1][k] - s.b[0][k]) * inv_baseline;
  const auto hf = [](const Vector3& b, double& h, double& f) {
    h = std::sqrt(b[0] * b[0] + b[1] * b[1]);
    f = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
  };
  hf(s.b[0], s.h1, s.f1);
  hf(s.b[1], s.h2, s.f2);
}

void Comparison::correct(MouraMinute& m) const {
  for (std::size_t k = 0; k < 2; ++k)
    if (correction_since_[k] != 0) m.b[k] = rotated(correction_[k], m.b[k]);
}

// The joint fit's part of the checkpoint. Its window (up to joint_fit_window_days of minutes) is most of
// the blob, so each minute is written compactly: a flag byte, then what always changes, then the coil
// only when one is commanded and the configured matrix only when it differs from the previous minute's
// (bit for bit, so the restored minutes are the same to the bit). Restored by pushing the minutes again
// into the fresh object's JointFit (JointFit::window()).
template <class Archive>
void Comparison::serialize_joint(Archive& ar) {
  bool has = joint_.has_value();
  ar(has);
  state::require(has == joint_.has_value(), "the joint fit (ComparisonOutputs::joint_fit)");
  if (!has) return;
  constexpr std::uint8_t kCoil = 1, kMatrix = 2, kDisturbed = 4;
  if constexpr (std::is_base_of_v<cereal::detail::InputArchiveBase, Archive>) {
    std::uint64_t n = 0;
    ar(n);
    JointFitMinute m;
    for (std::uint64_t i = 0; i < n; ++i) {
      std::uint8_t flags = 0;
      ar(flags, m.time, m.projection, m.tmp1, m.tmp2, m.down_box, m.reference, m.reference_f);
      m.disturbed = (flags & kDisturbed) != 0;
      if (flags & kCoil)
        ar(m.coil);
      else
        m.coil.fill(0);
      if (flags & kMatrix) ar(m.box_to_station);
      state::require(i > 0 || (flags & kMatrix), "the joint fit's window");
      joint_->push(m);
    }
    state::require(joint_->window().size() == n, "the joint fit's window (minutes out of order)");
  } else {
    const std::span<const JointFitMinute> w = joint_->window();
    ar(static_cast<std::uint64_t>(w.size()));
    const std::array<double, kAxisCount> zero{};
    for (std::size_t i = 0; i < w.size(); ++i) {
      JointFitMinute m = w[i];
      std::uint8_t flags = m.disturbed ? kDisturbed : 0;
      if (std::memcmp(m.coil.data(), zero.data(), sizeof zero) != 0) flags |= kCoil;
      if (i == 0 ||
          std::memcmp(m.box_to_station.data(), w[i - 1].box_to_station.data(), sizeof(double) * 9) != 0)
        flags |= kMatrix;
      ar(flags, m.time, m.projection, m.tmp1, m.tmp2, m.down_box, m.reference, m.reference_f);
      if (flags & kCoil) ar(m.coil);
      if (flags & kMatrix) ar(m.box_to_station);
    }
  }
  ar(joint_pending_, coil_, disturbed_hours_, joint_storm_minutes_, joint_disturbed_minutes_);
  ar(joint_fit_hour_, joint_out_, correction_, correction_since_);
}

// The K index (docs/activity.md, "Live"): a stream's minute (north, east in the station frame), its finals
// queued as they come.
void Comparison::push_kindex(std::size_t s, TimeNs time, double x, double y) {
  if (kindex_.empty()) return;
  KIndex& k = kindex_[s];
  k.push(time, x, y);
  ++kindex_minutes_[s];
  while (auto i = k.pop())
    kindex_out_.push_back({storms_[s].source, k.options().k9_nt, *i});
}

std::optional<KInterval> Comparison::kindex_provisional(std::size_t s) const {
  if (kindex_.empty()) return std::nullopt;
  std::vector<KInterval> p = kindex_[s].provisional();
  if (p.empty()) return std::nullopt;
  return p.back();
}

double Comparison::kindex_k9_nt(std::size_t s) const {
  return kindex_.empty() ? std::numeric_limits<double>::quiet_NaN() : kindex_[s].options().k9_nt;
}

// The K streams' part of the checkpoint (format 4), with the ComparisonKIndex they were made with. A
// checkpoint made with another one (a K9 changed, the K index switched on or off) is read through, and
// its K streams dropped: they start afresh with this object's settings, so that no stream mixes finals
// of two K9 scales (kindex_restarted()).
template <class Archive>
void Comparison::serialize_kindex(Archive& ar) {
  if constexpr (std::is_base_of_v<cereal::detail::InputArchiveBase, Archive>) {
    ComparisonKIndex saved;
    ar(saved.enabled, saved.k9_nt, saved.reference_k9_nt, saved.longitude_deg);
    std::vector<KIndex> k = make_kindex(saved);
    std::uint64_t n = 0;
    ar(n);
    state::require(n == k.size(), "the K index streams");
    for (KIndex& x : k)
      ar(x);
    std::array<std::uint64_t, 3> minutes{};
    std::deque<StreamKInterval> out;
    ar(minutes, out);
    kindex_restarted_ = !(saved == kindex_config_);
    if (kindex_restarted_) return;  // this object's fresh streams stay
    kindex_ = std::move(k);
    kindex_minutes_ = minutes;
    kindex_out_ = std::move(out);
  } else {
    ar(kindex_config_.enabled, kindex_config_.k9_nt, kindex_config_.reference_k9_nt,
       kindex_config_.longitude_deg);
    ar(static_cast<std::uint64_t>(kindex_.size()));
    for (KIndex& x : kindex_)
      ar(x);
    ar(kindex_minutes_, kindex_out_);
  }
}

void Comparison::finish() {
  filter_.finish();
  drain_filter();
  aligner_.finish();
  drain_aligner();
  if (seconds_) {
    seconds_->finish();
    drain_seconds();
    seconds_clock_->finish();
  }
  if (joint_) release_joint_fit(true);
  if (outputs_.offset_drift && have_drift_block_)
    for (const OffsetDriftEstimator& d : drift_)
      drift_out_.push_back(d.result());
  for (int s = 0; s < 3; ++s) {
    // The candidate in progress taken if it qualifies, as `moura storms` does at the end of its files.
    const auto u = static_cast<std::size_t>(s);
    commencement_[u].finish();
    while (auto c = commencement_[u].pop())
      commencements_[u].push_back(*c);
    drain_storms(s);
  }
}

double Comparison::new_coefficient(int axis, std::string* source, const JointFitResult* joint) const {
  const OffsetDriftEstimate e = drift_[static_cast<std::size_t>(axis)].result();
  const double applied = instrument_.sensor[static_cast<std::size_t>(axis / 3)]
                             .axis[static_cast<std::size_t>(axis % 3)]
                             .offset_drift_per_c;
  if (joint) {
    const JointFitSensorResult& s = joint->sensor[static_cast<std::size_t>(axis / 3)];
    if (s.valid) {
      if (source) *source = "joint_fit";
      return s.axes[static_cast<std::size_t>(axis % 3)].offset_drift_per_c.value;
    }
  }
  if (e.regression.valid) {
    if (source) *source = "regression";
    return e.regression.per_c;
  }
  if (e.eq22.valid) {
    if (source) *source = "eq22";
    return e.eq22.per_c;
  }
  if (source) *source = "applied";
  return applied;
}

void Comparison::fallback_sigma(int axis, const std::string& source, const OffsetDriftEstimate& e,
                                double& statistical, double& systematic) const {
  statistical = systematic = kNaN;
  const auto ui = static_cast<std::size_t>(axis);
  const AxisCalibration& cal = instrument_.sensor[ui / 3].axis[ui % 3];
  if (source == "regression") {
    statistical = e.regression.stderr_per_c;
    // The regression fits r = bias + δ·x and leaves ΔGAIN at the lab's: a ΔGAIN error δG aliases into its
    // slope by |q̄|·GAIN/OFFSET, q̄ the axis's mean projection (from the joint fit's minutes, when kept).
    if (!joint_ || cal.offset_nt == 0) return;
    double sum = 0, n = 0;
    for (const JointFitMinute& m : joint_->window())
      if (std::isfinite(m.projection[ui])) sum += m.projection[ui], n += 1;
    if (n > 0) systematic = cal.gain_drift_sigma_per_c * std::abs(sum / n * cal.gain / cal.offset_nt);
  } else if (source == "eq22") {
    // Eq. 22 takes the site's difference from the observatory (crust, baselines: unknown to it) for drift:
    // b nT move it by b·GAIN/(OFFSET·|T_SPT − T_OFFSET|), without bound.
    systematic = std::numeric_limits<double>::infinity();
  }
}

namespace {

// The words beside new_per_c.
std::string new_verdict(const AxisComparison& a) {
  if (a.new_source == "applied") return "no estimate from the data: the lab value";
  const double sigma = a.new_sigma_per_c;
  if (!std::isfinite(sigma) || !(sigma > 0))
    return fmt::format("cannot be told apart from the lab value here ({} gives no bounded σ)", a.new_source);
  const double z = (a.new_per_c - a.applied_per_c) / sigma;
  if (std::abs(z) < 2)
    return fmt::format("cannot be told apart from the lab value here ({:+.1f} σ from it)", z);
  return fmt::format("differs from the lab value by {:+.1f} σ", z);
}

}  // namespace

ComparisonResult Comparison::result() const {
  ComparisonResult out;
  out.instrument = instrument_.name;
  out.reference_source = reference_source_;
  out.frames = frames_;
  out.first_frame = first_frame_;
  out.last_frame = last_frame_;
  out.moura_minutes = moura_minutes_;
  out.reference_minutes = reference_minutes_;
  out.alignment = aligner_.counts();
  out.frame_check = checker_.stats();

  // Clock offset: the component whose differenced series correlates best.
  ClockOffsetSummary& co = out.clock_offset;
  co.applied_s = seconds_from_ns(clock_correction_ns_);
  co.reason = "no component gave a correlation peak";
  double best = -1;
  for (std::size_t k = 0; k < 3; ++k) {
    co.per_component[k] = clock_[k].result();
    const ClockOffsetResult& r = co.per_component[k];
    if (r.valid && r.peak_correlation > best) {
      best = r.peak_correlation;
      co.valid = true;
      co.reason.clear();
      co.offset_s = r.offset_s;
      co.component = std::string(1, "xyz"[k]);
    }
  }
  if (!co.valid && !co.per_component[0].reason.empty()) co.reason = co.per_component[0].reason;

  RotationSummary& rs = out.rotation;
  rs.estimate = rotation_.result();
  if (configured_n_ > 0) {
    // The mean of the minutes' M, projected back onto a rotation.
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(configured_sum_ / static_cast<double>(configured_n_),
                                                Eigen::ComputeFullU | Eigen::ComputeFullV);
    rs.configured = svd.matrixU() * svd.matrixV().transpose();
  }
  if (rs.estimate.valid) {
    const Eigen::Matrix3d d = rs.estimate.box_to_station * rs.configured.transpose();
    rs.difference_deg = std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) / kDeg;
  }

  if (seconds_clock_) out.seconds_clock = seconds_clock_->result();
  if (joint_) {
    out.joint_fit = joint_->result(fit_progress_);
    out.joint_fit_storm_minutes = joint_storm_minutes_;
    out.joint_fit_disturbed_minutes = joint_disturbed_minutes_;
  }
  std::array<double, kAxisCount> delta{};
  for (int i = 0; i < kAxisCount; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    AxisComparison& a = out.axes[ui];
    a.axis = kAxisNames[ui];
    a.applied_per_c = instrument_.sensor[ui / 3].axis[ui % 3].offset_drift_per_c;
    a.new_per_c = new_coefficient(i, &a.new_source, out.joint_fit ? &*out.joint_fit : nullptr);
    a.estimate = drift_[ui].result();
    if (a.new_source == "joint_fit") {
      const Uncertain& u = out.joint_fit->sensor[ui / 3].axes[ui % 3].offset_drift_per_c;
      a.new_sigma_per_c = u.sigma;
      a.new_sigma_statistical_per_c = u.statistical;
      a.new_sigma_systematic_per_c = u.systematic;
    } else if (a.new_source == "regression" || a.new_source == "eq22") {
      fallback_sigma(i, a.new_source, a.estimate, a.new_sigma_statistical_per_c,
                     a.new_sigma_systematic_per_c);
      a.new_sigma_per_c = std::isfinite(a.new_sigma_systematic_per_c)
                              ? std::hypot(a.new_sigma_statistical_per_c, a.new_sigma_systematic_per_c)
                              : a.new_sigma_systematic_per_c;
    }
    a.new_verdict = new_verdict(a);
    delta[ui] = a.new_per_c - a.applied_per_c;
    const AxisSums& t = axis_sums_[ui];
    const double d = delta[ui];
    a.residual = summary(t.n, t.r, t.rr, d * t.x, t.rr - 2 * d * t.rx + d * d * t.xx);
  }
  for (std::size_t s = 0; s < 2; ++s)
    for (std::size_t k = 0; k < 3; ++k) {
      const StationSums& t = station_sums_[s][k];
      double shift = 0, sq = t.rr;
      for (std::size_t j = 0; j < 3; ++j) {
        const double dj = delta[3 * s + j];
        shift += dj * t.a[j];
        sq -= 2 * dj * t.ra[j];
        for (std::size_t l = 0; l < 3; ++l)
          sq += dj * delta[3 * s + l] * t.aa[j][l];
      }
      out.station_residual[s][k] = summary(t.n, t.r, t.rr, shift, sq);
    }

  for (std::size_t s = 0; s < 3; ++s) {
    out.storms[s] = storms_[s];
    if (const auto& open = open_[s]) out.storms[s].events.push_back(*open);
    out.storms[s].latitude_deg = storm_[s].latitude_deg();
    out.storms[s].latitude_scale = storm_[s].latitude_scale();
  }
  const std::array<std::pair<std::size_t, std::size_t>, 3> pairs{{{0, 1}, {0, 2}, {1, 2}}};
  for (const auto& [i, j] : pairs)
    out.agreement.push_back(
        {out.storms[i].source, out.storms[j].source, agree(out.storms[i].events, out.storms[j].events)});
  return out;
}

std::string Comparison::save_state() const {
  std::ostringstream payload_stream(std::ios::out | std::ios::binary);
  {
    cereal::PortableBinaryOutputArchive ar(payload_stream);
    ar(*this);
  }
  const std::string payload = std::move(payload_stream).str();
  std::string out;
  out.reserve(kStateHeader + payload.size());
  out.append(kStateMagic.data(), kStateMagic.size());
  put_le(out, kStateVersion, 4);
  put_le(out, payload.size(), 8);
  put_le(out, crc32_of(payload), 4);
  out += payload;
  return out;
}

bool Comparison::restore_state(std::string_view blob, std::string& error) {
  if (blob.empty()) {
    error = "checkpoint is empty";
    return false;
  }
  if (std::memcmp(blob.data(), kStateMagic.data(), std::min(blob.size(), kStateMagic.size())) != 0) {
    error = "not a moura comparison checkpoint (no \"MOURACMP\" magic)";
    return false;
  }
  if (blob.size() < kStateHeader) {
    error = fmt::format("checkpoint truncated: {} bytes, the header alone is {}", blob.size(), kStateHeader);
    return false;
  }
  const auto version = static_cast<std::uint32_t>(get_le(blob, 8, 4));
  if (version != kStateVersion) {
    error = fmt::format("checkpoint format version {}, this build reads version {}", version, kStateVersion);
    return false;
  }
  const std::uint64_t length = get_le(blob, 12, 8);
  const std::string_view payload = blob.substr(kStateHeader);
  if (length != payload.size()) {
    error = length > payload.size()
                ? fmt::format("checkpoint truncated: {} of {} payload bytes", payload.size(), length)
                : fmt::format("checkpoint has {} bytes after its {}-byte payload", payload.size() - length,
                              length);
    return false;
  }
  if (crc32_of(payload) != static_cast<std::uint32_t>(get_le(blob, 20, 4))) {
    error = "checkpoint corrupt: its CRC-32 does not match";
    return false;
  }
  // Into a fresh object first: a failure half-way leaves this one untouched.
  Comparison restored(instrument_, config_, reference_source_, outputs_, kindex_config_);
  try {
    ViewBuffer buffer(payload);
    std::istream in(&buffer);
    {
      cereal::PortableBinaryInputArchive ar(in);
      ar(restored);
    }
    if (in.peek() != std::char_traits<char>::eof()) {
      error = "checkpoint payload not read to its end (written by another build?)";
      return false;
    }
  } catch (const std::exception& e) {
    error = fmt::format("checkpoint does not decode: {}", e.what());
    return false;
  }
  for (std::size_t s = 0; s < kStormStreams; ++s)
    restored.refresh_open(s);
  *this = std::move(restored);
  return true;
}

}  // namespace moura
