// `moura compare`: the whole comparison of issue 4 in batch (docs/architecture.md §2). It wires files to the
// very object the live service runs (fusion/comparison.hpp): raw frames (CSV v1) from
// service/raw_frame_file, reference minutes from IAGA-2002 files (X Y Z in the station frame), the
// config from service/config. The two inputs are merged in time, as they would arrive live with no
// delay; the result is JSON (docs/comparison.md, "moura compare").
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <numbers>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "fusion/comparison.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/rotation.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"
#include "service/cli/command.hpp"
#include "service/cli/shared.hpp"
#include "service/config.hpp"
#include "service/raw_frame_file.hpp"
#include "service/rows.hpp"

namespace moura::cli {

namespace {

using Json = nlohmann::ordered_json;

struct ReferencePoint {
  TimeNs time;
  double x, y, z, f;
};

struct Reference {
  std::string code;
  std::vector<ReferencePoint> minutes;  // in time order
  // One-second files: the seconds themselves too (X Y Z; f unused), for the clock offset on seconds.
  std::vector<ReferencePoint> seconds;
};

// IAGA-2002 files of one observatory → minutes in X Y Z F; second data go through the minute filter (the
// minute path: aligner, drift, rotation, joint fit, storms) and are kept as seconds for the clock.
bool load_reference(const std::vector<std::string>& paths, Reference& out) {
  std::vector<iaga::File> files;
  iaga::Joined joined;
  iaga::XyzConverter conv;
  if (!read_reference_xyz(paths, files, joined, conv)) return false;
  out.code = joined.first->header.iaga_code();
  std::transform(out.code.begin(), out.code.end(), out.code.begin(),
                 [](unsigned char c) { return std::toupper(c); });
  if (out.code.empty()) out.code = "REF";
  const double interval = joined.first->interval_s();
  const bool seconds = interval > 0 && interval < 60;
  MinuteFilter filter(4);
  const auto take_minutes = [&] {
    while (auto m = filter.pop())
      out.minutes.push_back({m->time, m->value[0], m->value[1], m->value[2], m->value[3]});
  };
  for (const iaga::Record& r : joined.records) {
    const iaga::XyzSample x = conv.convert(r);
    if (!seconds) {
      out.minutes.push_back({x.time, x.x, x.y, x.z, x.s});
      continue;
    }
    const std::array<double, 4> v{x.x, x.y, x.z, x.s};
    if (interval == 1) out.seconds.push_back({x.time, x.x, x.y, x.z, x.s});
    filter.push(x.time, v);
    take_minutes();
  }
  if (seconds) {
    filter.finish();
    take_minutes();
  }
  return true;
}

struct RunStats {
  std::uint64_t bad_lines = 0;
  std::uint64_t lines = 0;
  // Every offset-drift estimate popped, in order, as the store's rows (service/rows.hpp): the same
  // mapping as `moura serve`, so that a replay can be checked against what the live service stored.
  std::vector<EstimateRow> estimates;
};

// One pass over the raw file through a Comparison. nullopt (reported) when the file cannot be read.
std::optional<ComparisonResult> run_pass(const Config& config, const std::string& raw, const Reference& ref,
                                         bool report_bad_lines, int threads, RunStats& stats) {
  ComparisonOutputs outputs;
  outputs.joint_fit = true;  // batch: the joint fit of issue 16 (the live service: phase 3)
  outputs.seconds_clock = !ref.seconds.empty();  // a one-second reference: the clock on seconds
  Comparison comparison(config.instrument, config.comparison, ref.code, outputs);
  const auto take_estimates = [&] {
    while (auto e = comparison.pop_offset_drift())
      stats.estimates.push_back(estimate_row(config.instrument.name, *e));
  };
  std::size_t next_ref = 0, next_second = 0;
  constexpr std::uint64_t kShownBadLines = 20;
  RawFrameSink sink;
  sink.on_frame = [&](const RawFrame& f) {
    // The reference as if it arrived on time: every minute up to the frame's time first.
    while (next_ref < ref.minutes.size() && ref.minutes[next_ref].time <= f.time) {
      const ReferencePoint& p = ref.minutes[next_ref++];
      comparison.push_reference(p.time, p.x, p.y, p.z, p.f);
    }
    for (; next_second < ref.seconds.size() && ref.seconds[next_second].time <= f.time; ++next_second) {
      const ReferencePoint& p = ref.seconds[next_second];
      comparison.push_reference_second(p.time, p.x, p.y, p.z);
    }
    comparison.push_frame(f);
    take_estimates();
    while (comparison.pop_storm()) {
    }
  };
  sink.on_bad_line = [&](const Error& e, bool crc) {
    comparison.reject_line(crc);
    if (++stats.bad_lines <= kShownBadLines && report_bad_lines)
      fmt::print(stderr, "{} (frame dropped)\n", e.to_string());
  };
  // With threads > 1, threads − 1 workers read and parse chunks while this thread compares, in file order.
  const RawFrameReadResult r = read_raw_frames(raw, sink, RawFrameReadOptions{threads > 1 ? threads - 1 : 0});
  if (report_bad_lines && stats.bad_lines > kShownBadLines)
    fmt::print(stderr, "... and {} more bad lines\n", stats.bad_lines - kShownBadLines);
  if (!r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return std::nullopt;
  }
  stats.lines = r.lines;
  for (; next_second < ref.seconds.size(); ++next_second) {
    const ReferencePoint& p = ref.seconds[next_second];
    comparison.push_reference_second(p.time, p.x, p.y, p.z);
  }
  for (; next_ref < ref.minutes.size(); ++next_ref) {
    const ReferencePoint& p = ref.minutes[next_ref];
    comparison.push_reference(p.time, p.x, p.y, p.z, p.f);
    take_estimates();
  }
  comparison.finish();
  take_estimates();  // the end of the run closes the last (partial) block
  return comparison.result();
}

// Numbers rounded to a fixed count of decimals (the JSON stays readable and byte-stable); NaN → null.
Json num(double v, int decimals) {
  if (!std::isfinite(v)) return Json(nullptr);
  const double scale = std::pow(10.0, decimals);
  const double r = std::round(v * scale) / scale;
  return Json(r == 0 ? 0.0 : r);
}
Json maybe_time(bool valid, TimeNs t) {
  return valid ? Json(format_iso8601(t)) : Json(nullptr);
}

Json matrix_json(const Eigen::Matrix3d& m) {
  Json a = Json::array();
  for (int r = 0; r < 3; ++r)
    a.push_back(Json::array({num(m(r, 0), 9), num(m(r, 1), 9), num(m(r, 2), 9)}));
  return a;
}

Json residual_json(const ResidualSummary& r) {
  return Json{{"n", r.n},
              {"mean_before_nt", num(r.mean_before_nt, 3)},
              {"rms_before_nt", num(r.rms_before_nt, 3)},
              {"mean_after_nt", num(r.mean_after_nt, 3)},
              {"rms_after_nt", num(r.rms_after_nt, 3)}};
}

// Fixed decimals like the rest, but enough for a live-against-replay check to compare tightly:
// ΔOFFSET to 1e-12 °C⁻¹ (≥ 9 significant digits from 1e-3 °C⁻¹, every Table 5 value) and its
// standard error to 1e-15 °C⁻¹ (≥ 9 digits from 1e-6 °C⁻¹ = 1 ppm/°C).
Json estimate_json(const EstimateRow& e) {
  return Json{{"time", format_iso8601(e.time)},
              {"axis", e.axis},
              {"eq22_ppm_per_c", num(e.eq22_ppm_per_c, 1)},
              {"per_c", num(e.per_c, 12)},
              {"stderr_per_c", num(e.stderr_per_c, 15)},
              {"bias_nt", num(e.bias_nt, 3)},
              {"temperature_span_c", num(e.temperature_span_c, 3)},
              {"n", e.n},
              {"status", e.status}};
}

// An estimate with its 1σ split (fusion/joint_fit.hpp's Uncertain).
Json uncertain_json(const Uncertain& u, int decimals) {
  return Json{{"value", num(u.value, decimals)},
              {"sigma", num(u.sigma, decimals + 2)},
              {"statistical", num(u.statistical, decimals + 2)},
              {"systematic", num(u.systematic, decimals + 2)}};
}

Json joint_axis_json(const JointFitAxisResult& a) {
  return Json{{"bias_nt", uncertain_json(a.bias_nt, 3)},
              {"offset_drift_per_c", uncertain_json(a.offset_drift_per_c, 7)},
              {"gain_drift_per_c", uncertain_json(a.gain_drift_per_c, 7)},
              {"thermal_nt_per_c", uncertain_json(a.thermal_nt_per_c, 4)},
              {"coil_constant_per_c", uncertain_json(a.coil_constant_per_c, 7)},
              {"offset_gain_correlation", num(a.offset_gain_correlation, 4)},
              {"gain_separable", a.gain_separable},
              {"verdict", a.verdict},
              {"eq22_per_c", uncertain_json(a.eq22_per_c, 7)},
              {"mean_projection_nt", num(a.mean_projection_nt, 1)},
              {"residual_scale_nt", num(a.scale_nt, 3)},
              {"residual_rms_before_nt", num(a.rms_before_nt, 3)},
              {"residual_rms_after_nt", num(a.rms_after_nt, 3)},
              {"n", a.n}};
}

constexpr double kDegree = std::numbers::pi / 180;

// The adopted box→station rotation from the joint fit: the two sensors' small angles ω (R·M0ᵀ = exp([ω]×))
// averaged with inverse-variance weights per angle; their errors share the site's and the reference's
// noise, so the σ is combined as for fully correlated errors (w₁σ₁ + w₂σ₂), which never claims more than
// the better sensor alone.
struct AdoptedRotation {
  bool valid = false;
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Identity(), configured = Eigen::Matrix3d::Identity();
  std::array<Uncertain, 3> angle_deg{};  // north, east, down
  Eigen::Matrix3d scale_skew = Eigen::Matrix3d::Zero(), scale_skew_sigma = Eigen::Matrix3d::Zero();
};

AdoptedRotation adopted_rotation(const JointFitResult& jf) {
  AdoptedRotation out;
  std::vector<const JointFitSensorResult*> ok;
  for (const JointFitSensorResult& s : jf.sensor)
    if (s.valid) ok.push_back(&s);
  if (ok.empty()) return out;
  out.valid = true;
  out.configured = ok[0]->configured;
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    double wsum = 0;
    for (const JointFitSensorResult* s : ok)
      wsum += 1 / std::max(1e-30, s->angle_deg[uk].sigma * s->angle_deg[uk].sigma);
    Uncertain& u = out.angle_deg[uk];
    for (const JointFitSensorResult* s : ok) {
      const Uncertain& a = s->angle_deg[uk];
      const double w = 1 / std::max(1e-30, a.sigma * a.sigma) / wsum;
      u.value += w * a.value;
      u.sigma += w * a.sigma;
      u.statistical += w * a.statistical;
      u.systematic += w * a.systematic;
    }
    omega(k) = u.value * kDegree;
  }
  for (const JointFitSensorResult* s : ok) {
    out.scale_skew += s->scale_skew / static_cast<double>(ok.size());
    out.scale_skew_sigma += s->scale_skew_sigma / static_cast<double>(ok.size());
  }
  const double a = omega.norm();
  const Eigen::Matrix3d r =
      a > 0 ? Eigen::AngleAxisd(a, omega / a).toRotationMatrix() : Eigen::Matrix3d::Identity();
  out.matrix = r * out.configured;
  return out;
}

Json joint_sensor_json(const JointFitSensorResult& s) {
  Json angles = Json::object();
  constexpr std::array<const char*, 3> kNed{"north", "east", "down"};
  for (std::size_t k = 0; k < 3; ++k)
    angles[kNed[k]] = uncertain_json(s.angle_deg[k], 4);
  Json j{{"valid", s.valid}, {"reason", s.reason}};
  if (!s.valid) return j;
  j["thermal_lag_s"] = uncertain_json(s.tau_s, 1);
  j["clock_s"] = uncertain_json(s.clock_s, 3);
  j["rotation"] = Json{{"matrix", matrix_json(s.rotation)},
                       {"response", matrix_json(s.response)},
                       {"symmetric", matrix_json(s.symmetric)},
                       {"scale_skew", matrix_json(s.scale_skew)},
                       {"scale_skew_sigma", matrix_json(s.scale_skew_sigma)},
                       {"angles_deg", angles},
                       {"difference_from_configured_deg", num(s.rotation_difference_deg, 4)},
                       {"used_gravity", s.used_gravity},
                       {"gravity_sigma_deg", num(s.gravity_sigma_deg, 4)}};
  const ScalarCheck& c = s.scalar;
  j["scalar_check"] = Json{{"valid", c.valid},
                           {"n", c.n},
                           {"mean_before_nt", num(c.mean_before_nt, 3)},
                           {"rms_before_nt", num(c.rms_before_nt, 3)},
                           {"slope_before_nt_per_c", num(c.slope_before_nt_per_c, 4)},
                           {"mean_after_nt", num(c.mean_after_nt, 3)},
                           {"rms_after_nt", num(c.rms_after_nt, 3)},
                           {"slope_after_nt_per_c", num(c.slope_after_nt_per_c, 4)}};
  j["temperature_c"] = Json{{"mean", num(s.temperature_mean_c, 3)},
                            {"p02", num(s.temperature_p02_c, 3)},
                            {"p98", num(s.temperature_p98_c, 3)},
                            {"span", num(s.temperature_span_c, 3)}};
  j["n"] = s.n;
  j["days"] = s.days;
  j["gated_minutes"] = s.gated_minutes;
  j["tmp_spikes"] = s.tmp_spikes;
  j["gravity_spikes"] = s.gravity_spikes;
  j["iterations"] = s.iterations;
  j["converged"] = s.converged;
  j["notes"] = s.notes;
  return j;
}

Json agreement_json(const StormAgreementSummary& g, const char* a_name, const char* b_name) {
  Json matched = Json::array();
  for (const StormMatch& m : g.agreement.matched)
    matched.push_back(Json{{a_name, m.a},
                           {b_name, m.b},
                           {"onset_difference_s", num(m.onset_difference_s, 0)},
                           {"minimum_difference_s", num(m.minimum_difference_s, 0)},
                           {"delta_h_ratio", num(m.delta_h_ratio, 3)},
                           {"same_class", m.same_class}});
  return Json{{"a", g.a},
              {"b", g.b},
              {"score", num(g.agreement.score, 3)},
              {"matched", matched},
              {std::string("only_") + a_name, g.agreement.only_a},
              {std::string("only_") + b_name, g.agreement.only_b}};
}

// The schema of docs/comparison.md ("JSON of moura compare"), with the additions documented there.
Json result_json(const ComparisonResult& r, const RunStats& stats, const std::vector<std::string>& files,
                 double first_pass_offset_s, bool two_pass, bool config_apply_rotation,
                 double rotation_warn_sigma_deg) {
  Json j;
  j["schema"] = "moura.compare/2";
  const JointFitResult* jf = r.joint_fit ? &*r.joint_fit : nullptr;
  // The joint fit's clock is adopted when it is valid and tells the clock to within kClockAdoptSigmaS (1σ);
  // a quiet campaign whose variation is one daily shape leaves it at tens of seconds.
  constexpr double kClockAdoptSigmaS = 1.0;
  const bool jf_clock =
      jf && (jf->sensor[0].valid || jf->sensor[1].valid) && jf->clock_s.sigma <= kClockAdoptSigmaS;
  j["station"] = r.instrument;
  j["reference"] = Json{{"observatory", r.reference_source}, {"files", files}};
  j["span"] = Json{{"start", maybe_time(r.frames > 0, r.first_frame)},
                   {"end", maybe_time(r.frames > 0, r.last_frame)},
                   {"minutes", r.moura_minutes},
                   {"matched", r.alignment.matched},
                   {"reference_minutes", r.reference_minutes},
                   {"frames", r.frames},
                   {"lines", stats.lines}};

  const ClockOffsetSummary& co = r.clock_offset;
  // The seconds path (a one-second reference) is adopted when it determines the clock; else the minutes
  // path: the joint fit's clock when it is valid and its σ is at most 1 s, else the cross-correlation's.
  const SecondsClockEstimate* sec =
      r.seconds_clock && r.seconds_clock->combined.valid ? &r.seconds_clock->combined : nullptr;
  // The offset of the raw stamps: what was corrected in this run plus what is still found.
  if (sec)
    j["clock_offset_s"] = num(co.applied_s + sec->offset_s, 3);
  else if (jf_clock)
    j["clock_offset_s"] = num(co.applied_s + jf->clock_s.value, 3);
  else
    j["clock_offset_s"] = co.valid ? num(co.applied_s + co.offset_s, 3) : Json(nullptr);
  Json per = Json::object();
  const ClockOffsetResult* best = nullptr;
  for (std::size_t k = 0; k < 3; ++k) {
    const ClockOffsetResult& c = co.per_component[k];
    if (co.valid && co.component == std::string(1, "xyz"[k])) best = &c;
    per[std::string(1, "xyz"[k])] =
        Json{{"valid", c.valid},
             {"offset_s", c.valid ? num(co.applied_s + c.offset_s, 3) : Json(nullptr)},
             {"peak_correlation", num(c.peak_correlation, 4)},
             {"n", c.n},
             {"reason", c.reason}};
  }
  const auto seconds_json = [&](const SecondsClockEstimate& e) {
    return Json{{"valid", e.valid},
                {"reason", e.reason},
                {"offset_s", num(co.applied_s + e.offset_s, 3)},
                {"sigma_s", num(e.sigma_s, 3)},
                {"sigma_statistical_s", num(e.sigma_statistical_s, 3)},
                {"sigma_systematic_s", num(e.sigma_systematic_s, 3)},
                {"peak_lag", e.peak_lag},
                {"sub_sample", num(e.sub_sample, 3)},
                {"peak_correlation", num(e.peak_correlation, 4)},
                {"n", e.n},
                {"blocks", e.blocks}};
  };
  Json seconds = nullptr;
  std::string note;
  if (r.seconds_clock) {
    const SecondsClockResult& sr = *r.seconds_clock;
    seconds = seconds_json(sr.combined);
    seconds["components"] = "x+y+z";
    Json sp = Json::object();
    for (std::size_t k = 0; k < 3; ++k)
      sp[std::string(1, "xyz"[k])] = seconds_json(sr.component[k]);
    seconds["per_component"] = sp;
    seconds["moura_seconds"] = sr.moura_seconds;
    seconds["reference_seconds"] = sr.reference_seconds;
    seconds["paired_seconds"] = sr.paired_seconds;
    seconds["suppressed_seconds"] = sr.suppressed_seconds;
    seconds["masked_differences"] = sr.masked;
    note = sec ? "one-second reference: the seconds path is adopted (clock_offset.seconds); the minutes "
                 "path's estimates stay under correlation_offset_s and joint_fit.clock_s"
               : "one-second reference, but the seconds path did not determine the clock (" +
                     sr.combined.reason + "): the minutes path is adopted";
  }
  const char* source = sec ? "seconds" : jf_clock ? "joint_fit" : (co.valid ? "correlation" : "none");
  const auto sigma = [&](double Uncertain::*part, double SecondsClockEstimate::*spart) -> Json {
    if (sec) return num(sec->*spart, 3);
    return jf_clock ? num(jf->clock_s.*part, 3) : Json(nullptr);
  };
  j["clock_offset"] = Json{
      {"valid", sec != nullptr || co.valid},
      {"reason", sec ? "" : co.reason},
      {"path", sec ? "seconds" : "minutes"},
      {"source", source},
      {"note", note},
      {"peak_lag", best ? best->peak_lag : 0},
      {"peak_correlation", best ? num(best->peak_correlation, 4) : Json(nullptr)},
      {"n", best ? best->n : 0},
      {"applied", co.applied_s != 0},
      {"applied_s", num(co.applied_s, 3)},
      {"remaining_s", sec        ? num(sec->offset_s, 3)
                      : co.valid ? num(co.offset_s, 3)
                                 : Json(nullptr)},
      {"two_pass", two_pass},
      {"first_pass_s", two_pass ? num(first_pass_offset_s, 3) : Json(nullptr)},
      {"component", co.component},
      {"per_component", per},
      {"correlation_offset_s", co.valid ? num(co.applied_s + co.offset_s, 3) : Json(nullptr)},
      {"sigma_s", sigma(&Uncertain::sigma, &SecondsClockEstimate::sigma_s)},
      {"sigma_statistical_s", sigma(&Uncertain::statistical, &SecondsClockEstimate::sigma_statistical_s)},
      {"sigma_systematic_s", sigma(&Uncertain::systematic, &SecondsClockEstimate::sigma_systematic_s)},
      {"seconds", seconds}};

  const RotationResult& rot = r.rotation.estimate;
  const Json vector_fit{
      {"valid", rot.valid},
      {"reason", rot.reason},
      {"matrix", matrix_json(rot.box_to_station)},
      {"angles_deg",
       Json{{"roll", num(rot.roll_deg, 4)}, {"pitch", num(rot.pitch_deg, 4)}, {"yaw", num(rot.yaw_deg, 4)}}},
      {"uncertainty_deg", Json{{"north", num(rot.sigma_deg.x(), 4)},
                               {"east", num(rot.sigma_deg.y(), 4)},
                               {"down", num(rot.sigma_deg.z(), 4)}}},
      {"residual_rms_nt", num(rot.residual_rms_nt, 3)},
      {"used_gravity", rot.used_gravity},
      {"ill_conditioned", rot.ill_conditioned},
      {"warning", rot.warning},
      {"n", rot.n},
      {"difference_from_configured_deg", rot.valid ? num(r.rotation.difference_deg, 4) : Json(nullptr)}};
  const AdoptedRotation adopted = jf ? adopted_rotation(*jf) : AdoptedRotation{};
  const Json apply_rotation{
      {"configured", config_apply_rotation},
      {"applied", false},
      {"note", config_apply_rotation
                   ? "comparison.apply_rotation = true: reported only; moura compare's "
                     "residuals use the configured matrix, and the live service applies the "
                     "adopted rotation to the samples it publishes (docs/comparison.md)"
                   : "reported only (comparison.apply_rotation = false)"}};
  // The joint fit's rotation is adopted only when it is certain to rotation_warn_sigma_deg (total 1σ):
  // where the variations do not span three directions (a synthetic Sq of one daily shape) the full 3×3 G
  // is not determined, and its polar factor can be tens of degrees off with a linearised σ of ~1°.
  const double adopted_total = std::sqrt(adopted.angle_deg[0].sigma * adopted.angle_deg[0].sigma +
                                         adopted.angle_deg[1].sigma * adopted.angle_deg[1].sigma +
                                         adopted.angle_deg[2].sigma * adopted.angle_deg[2].sigma);
  const bool adopt_rotation = adopted.valid && adopted_total <= rotation_warn_sigma_deg;
  if (adopt_rotation) {
    const Eigen::Vector3d e = euler_zyx(adopted.matrix) / kDegree;
    const Eigen::Matrix3d d = adopted.matrix * r.rotation.configured.transpose();
    const double diff = std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) / kDegree;
    const auto& a = adopted.angle_deg;
    const auto part = [&](auto get) {
      return Json{{"north", num(get(a[0]), 4)}, {"east", num(get(a[1]), 4)}, {"down", num(get(a[2]), 4)}};
    };
    j["rotation"] = Json{
        {"valid", true},
        {"reason", ""},
        {"source", "joint_fit"},
        {"matrix", matrix_json(adopted.matrix)},
        {"angles_deg", Json{{"roll", num(e(0), 4)}, {"pitch", num(e(1), 4)}, {"yaw", num(e(2), 4)}}},
        {"uncertainty_deg",
         Json{
             {"north", num(a[0].sigma, 4)},
             {"east", num(a[1].sigma, 4)},
             {"down", num(a[2].sigma, 4)},
             {"total",
              num(std::sqrt(a[0].sigma * a[0].sigma + a[1].sigma * a[1].sigma + a[2].sigma * a[2].sigma), 4)},
             {"statistical", part([](const Uncertain& u) { return u.statistical; })},
             {"systematic", part([](const Uncertain& u) { return u.systematic; })}}},
        {"angles_from_configured_deg", part([](const Uncertain& u) { return u.value; })},
        {"scale_skew", matrix_json(adopted.scale_skew)},
        {"scale_skew_sigma", matrix_json(adopted.scale_skew_sigma)},
        {"residual_rms_nt", vector_fit["residual_rms_nt"]},
        {"used_gravity", (jf->sensor[0].valid && jf->sensor[0].used_gravity) ||
                             (jf->sensor[1].valid && jf->sensor[1].used_gravity)},
        {"ill_conditioned", false},
        {"warning", ""},
        {"n", jf->sensor[0].n + jf->sensor[1].n},
        {"configured_matrix", matrix_json(r.rotation.configured)},
        {"difference_from_configured_deg", num(diff, 4)},
        {"apply_rotation", apply_rotation},
        {"vector_fit", vector_fit}};
  } else {
    Json v = vector_fit;
    v["source"] = "vector_fit";
    v["joint_fit_not_adopted"] =
        adopted.valid ? fmt::format(
                            "the joint fit's rotation is uncertain to {:.3f}° (total 1σ), more than "
                            "rotation_warn_sigma_deg = {:g}°: see joint_fit.sensors.*.rotation",
                            adopted_total, rotation_warn_sigma_deg)
                      : std::string(jf ? "the joint fit is not valid" : "no joint fit");
    v["uncertainty_deg"]["total"] = num(std::sqrt(rot.sigma_deg.squaredNorm()), 4);
    v["configured_matrix"] = matrix_json(r.rotation.configured);
    v["apply_rotation"] = apply_rotation;
    v["vector_fit"] = vector_fit;
    j["rotation"] = v;
  }

  const FrameCheckStats& fc = r.frame_check;
  Json axes = Json::object();
  for (std::size_t i = 0; i < r.axes.size(); ++i) {
    const AxisComparison& a = r.axes[i];
    const Eq22Estimate& e = a.estimate.eq22;
    const RegressionEstimate& g = a.estimate.regression;
    const JointFitAxisResult* jf_axis =
        jf && jf->sensor[i / 3].valid ? &jf->sensor[i / 3].axes[i % 3] : nullptr;
    Json reasons = Json::object();
    for (int k = 0; k < kAxisReasonCount; ++k)
      reasons[std::string(to_string(static_cast<AxisReason>(k)))] = fc.axis[i][static_cast<std::size_t>(k)];
    axes[a.axis] = Json{
        {"offset_drift",
         Json{{"eq22_ppm_per_c", e.valid ? num(e.ppm_per_c, 1) : Json(nullptr)},
              {"eq22_per_c", e.valid ? num(e.per_c, 7) : Json(nullptr)},
              {"eq22_valid", e.valid},
              {"eq22_reason", e.reason},
              {"eq22_temperature_c", num(e.temperature_c, 3)},
              {"eq22_mean_difference_nt", num(e.mean_difference_nt, 3)},
              {"regression", Json{{"valid", g.valid},
                                  {"reason", g.reason},
                                  {"per_c", g.valid ? num(g.per_c, 7) : Json(nullptr)},
                                  {"ppm_per_c", g.valid ? num(g.ppm_per_c, 1) : Json(nullptr)},
                                  {"stderr_per_c", g.valid ? num(g.stderr_per_c, 7) : Json(nullptr)},
                                  {"stderr_ppm_per_c", g.valid ? num(g.stderr_ppm_per_c, 1) : Json(nullptr)},
                                  {"bias_nt", g.valid ? num(g.bias_nt, 3) : Json(nullptr)},
                                  {"stderr_bias_nt", g.valid ? num(g.stderr_bias_nt, 3) : Json(nullptr)},
                                  {"temperature_span_c", num(g.temperature_span_c, 3)},
                                  {"temperature_min_c", num(g.temperature_min_c, 3)},
                                  {"temperature_max_c", num(g.temperature_max_c, 3)},
                                  {"n", g.n},
                                  {"clusters", g.clusters}}},
              {"applied_per_c", num(a.applied_per_c, 7)},
              {"new_per_c", num(a.new_per_c, 7)},
              {"new_source", a.new_source},
              {"new_sigma_per_c", num(a.new_sigma_per_c, 9)},
              {"new_sigma_statistical_per_c", num(a.new_sigma_statistical_per_c, 9)},
              {"new_sigma_systematic_per_c", num(a.new_sigma_systematic_per_c, 9)},
              {"new_verdict", a.new_verdict},
              {"eq22_sigma_per_c", jf_axis ? num(jf_axis->eq22_per_c.sigma, 9) : Json(nullptr)},
              {"joint_fit", jf_axis ? joint_axis_json(*jf_axis) : Json(nullptr)}}},
        {"residual_rms_nt",
         Json{{"before", num(a.residual.rms_before_nt, 3)}, {"after", num(a.residual.rms_after_nt, 3)}}},
        {"residual", residual_json(a.residual)},
        {"suppressed_frames", fc.transmission_errors(static_cast<int>(i))},
        {"suppressed_by_reason", reasons}};
  }
  j["axes"] = axes;

  // Station components: sensor 1 under X Y Z (the schema's), both sensors in `by_sensor`.
  constexpr std::array<const char*, 3> kXyz{"X", "Y", "Z"};
  Json station = Json::object(), by_sensor = Json::object();
  for (std::size_t s = 0; s < 2; ++s) {
    Json one = Json::object();
    for (std::size_t k = 0; k < 3; ++k) {
      const ResidualSummary& rs = r.station_residual[s][k];
      one[kXyz[k]] = Json{{"before", num(rs.rms_before_nt, 3)},
                          {"after", num(rs.rms_after_nt, 3)},
                          {"mean_before", num(rs.mean_before_nt, 3)},
                          {"mean_after", num(rs.mean_after_nt, 3)},
                          {"n", rs.n}};
      if (s == 0) station[kXyz[k]] = one[kXyz[k]];
    }
    by_sensor[fmt::format("sensor{}", s + 1)] = one;
  }
  station["by_sensor"] = by_sensor;
  j["residual_rms_nt"] = station;

  Json storms = Json::array();
  for (const StreamStorms& s : r.storms)
    for (const StormEvent& e : s.events) {
      // delta_h_nt is the OBSERVED ΔH (station nT); the detector's Dst-equivalent (latitude-scaled) one,
      // which the class is decided from, is delta_h_scaled_nt (fusion/storm_detector.hpp).
      storms.push_back(storm_json(e, s.latitude_scale));
    }
  j["storms"] = storms;
  Json estimates = Json::array();
  for (const EstimateRow& e : stats.estimates)
    estimates.push_back(estimate_json(e));
  j["estimates"] = estimates;
  Json streams = Json::array();
  for (const StreamStorms& s : r.storms)
    streams.push_back(Json{{"source", s.source},
                           {"minutes", s.minutes},
                           {"events", s.events.size()},
                           {"latitude_deg", num(s.latitude_deg, 2)},
                           {"latitude_scale", num(s.latitude_scale, 3)}});
  j["storm_streams"] = streams;
  if (jf) {
    Json sensors = Json::object();
    for (std::size_t s = 0; s < 2; ++s)
      sensors[fmt::format("sensor{}", s + 1)] = joint_sensor_json(jf->sensor[s]);
    j["joint_fit"] =
        Json{{"valid", jf->sensor[0].valid || jf->sensor[1].valid},
             {"minutes", jf->minutes},
             {"storm_minutes", r.joint_fit_storm_minutes},
             {"disturbed_minutes", r.joint_fit_disturbed_minutes},
             // No valid sensor fit: no clock (not 0 ± 0).
             {"clock_s",
              jf->sensor[0].valid || jf->sensor[1].valid ? uncertain_json(jf->clock_s, 3) : Json(nullptr)},
             {"clock_difference_s", jf->clock_combination.combined
                                        ? uncertain_json(jf->clock_combination.difference_s, 3)
                                        : Json(nullptr)},
             {"clock_note", jf->clock_combination.note},
             {"sensors", sensors}};
  } else {
    j["joint_fit"] = nullptr;
  }
  // r.agreement: sensor1/sensor2, sensor1/reference, sensor2/reference.
  j["storm_agreement"] = agreement_json(r.agreement[1], "moura", "reference");
  Json pairs = Json::array();
  for (const StormAgreementSummary& g : r.agreement)
    pairs.push_back(agreement_json(g, "a", "b"));
  j["storm_agreement_pairs"] = pairs;
  j["aligner"] = Json{{"matched", r.alignment.matched},
                      {"unmatched", r.alignment.unmatched},
                      {"late_reference", r.alignment.late_reference},
                      {"early_reference", r.alignment.early_reference},
                      {"duplicate", r.alignment.duplicate},
                      {"out_of_order", r.alignment.out_of_order}};
  j["frame_check"] = Json{{"lines", fc.lines},         {"frames", fc.frames},
                          {"malformed", fc.malformed}, {"crc", fc.crc},
                          {"repeat", fc.repeat},       {"time_backwards", fc.time_backwards},
                          {"gaps", fc.gaps},           {"frames_missing", fc.frames_missing}};
  // The other channels' spikes, replaced by their recent median (frames), by channel name.
  Json channels = Json::object();
  for (std::size_t c = 0; c < static_cast<std::size_t>(kChannelCount); ++c)
    channels[kChannelNames[c]] = fc.channel_spikes[c];
  j["frame_check"]["channel_spikes"] = channels;
  return j;
}

struct CompareOptions {
  std::string config, raw, out;
  std::vector<std::string> reference;
  int threads = 2;
};

int run_compare(const CompareOptions& o) {
  Config config;
  if (const ConfigResult c = load_config(o.config, config); !c) {
    fmt::print(stderr, "{}\n", c.error->to_string());
    return kBadInput;
  }
  if (config.comparison.correct_clock && o.raw == "-") {
    fmt::print(stderr, "--raw -: comparison.correct_clock needs two passes over the frames, so a file\n");
    return kBadInput;
  }
  Reference ref;
  if (!load_reference(o.reference, ref)) return kBadInput;
  RunStats stats;
  std::optional<ComparisonResult> result = run_pass(config, o.raw, ref, true, o.threads, stats);
  if (!result) return kBadInput;
  if (result->frames == 0) {
    fmt::print(stderr, "{}: no frame passed the checks (of {} data lines)\n", o.raw, stats.lines);
    return kBadInput;
  }
  // Correcting by the estimate needs it before the minutes are made: a second pass with the
  // frames' times corrected by what the first found (the live service applies the stored estimate).
  double first_pass_s = 0;
  bool two_pass = false;
  const bool seconds_valid = result->seconds_clock && result->seconds_clock->combined.valid;
  if (config.comparison.correct_clock && (seconds_valid || result->clock_offset.valid)) {
    // By the seconds path's estimate when it is valid, else by the cross-correlation's on minutes.
    first_pass_s = result->clock_offset.applied_s +
                   (seconds_valid ? result->seconds_clock->combined.offset_s : result->clock_offset.offset_s);
    Config corrected = config;
    corrected.comparison.clock_offset_s = first_pass_s;
    RunStats again;
    result = run_pass(corrected, o.raw, ref, false, o.threads, again);
    if (!result) return kFailure;                  // the file was readable a moment ago
    stats.estimates = std::move(again.estimates);  // those of the result reported
    two_pass = true;
  }
  if (result->alignment.matched == 0)
    fmt::print(stderr, "note: no MOURA minute found its reference minute ({} MOURA, {} reference minutes)\n",
               result->moura_minutes, result->reference_minutes);
  return write_output(o.out, json_text(result_json(*result, stats, o.reference, first_pass_s, two_pass,
                                                   config.comparison.apply_rotation,
                                                   config.comparison.rotation_warn_sigma_deg),
                                       2) +
                                 "\n");
}

}  // namespace

void add_compare_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<CompareOptions>();
  CLI::App* cmd =
      app.add_subcommand("compare",
                         "the whole comparison with an observatory in batch: clock offset, rotation, ΔOFFSET "
                         "per axis (Eq. 22 and a "
                         "regression), residuals before and after, storms (JSON, docs/comparison.md)");
  cmd->add_option("--config", o->config, "the instrument's calibration and [comparison] settings (TOML)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--raw", o->raw, "raw frames, CSV v1 ('-' for stdin)")->required();
  cmd->add_option("--reference", o->reference, "IAGA-2002 files of one observatory (minutes, or seconds)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", o->out, "result JSON ('-' for stdout)")->required();
  cmd->add_option("--threads", o->threads,
                  "1: all on one thread; N > 1: N - 1 threads read and parse the raw frames beside the one "
                  "that compares (default 2: one parsing thread keeps ahead of the rest)")
      ->check(CLI::Range(1, 64));
  cmd->callback([o, &exit_code] { exit_code = run_compare(*o); });
}

}  // namespace moura::cli
