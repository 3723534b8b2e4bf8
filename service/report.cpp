#include "service/report.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "fusion/instrument_config.hpp"
#include "fusion/kindex.hpp"
#include "service/atomic_file.hpp"
#include "service/report/assets.hpp"  // generated at build time (service/report/embed.cmake)
#include "service/version.hpp"

namespace moura {

namespace {

using json = nlohmann::ordered_json;

constexpr int kMinutesPerDay = 1440;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::array<const char*, 4> kComponents{"X", "Y", "Z", "H"};
// The frame check's reasons (fusion/frame_check.hpp) in the order shown; saturation is not a
// transmission error (Table 13 counts range, symmetry and spike).
constexpr std::array<const char*, 4> kReasons{"adc_range", "symmetry", "spike", "saturated"};

// Decimals kept: nT and °C to 1 pT / 1 m°C (far below the instrument's noise), ppm/°C to 0.001.
constexpr int kNtDecimals = 3, kCDecimals = 3, kPpmDecimals = 3, kFractionDecimals = 4;

// The rounded number (core/json_text.hpp) in JSON (null when absent) and in CSV (empty when absent).
json jnum(double v, int decimals) {
  return json_rounded<json>(v, decimals);
}
std::string cnum(double v, int decimals) {
  const double r = round_to(v, decimals);
  return std::isfinite(r) ? fmt::format("{}", r) : "";
}
json jarray(const std::vector<double>& v, int decimals) {
  json a = json::array();
  for (double x : v)
    a.push_back(jnum(x, decimals));
  return a;
}

std::int64_t seconds_of(TimeNs t) {
  return floor_div(t, kNsPerSecond);
}

std::string date_text(std::int64_t day) {
  const CivilDate c = civil_from_days(day);
  return fmt::format("{:04}-{:02}-{:02}", c.year, c.month, c.day);
}

// A CSV field: quoted when it holds a comma, a quote or a line end.
std::string csv_text(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"') out += '"';
    out += ch;
  }
  return out + "\"";
}

std::string html_escape(std::string_view s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

// Text placed inside <script> or <style>: a "</" would close the element early.
std::string inline_safe(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    out += s[i];
    if (s[i] == '<' && i + 1 < s.size() && s[i + 1] == '/') out += '\\';
  }
  return out;
}

bool complete(const std::array<double, 3>& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// One stream's X Y Z H over the day's minutes (NaN where absent).
struct Vectors {
  std::array<std::vector<double>, 4> c;
  Vectors() {
    for (auto& v : c)
      v.assign(kMinutesPerDay, kNaN);
  }
  void set(int minute, const std::array<double, 3>& xyz) {
    const auto m = static_cast<std::size_t>(minute);
    for (std::size_t k = 0; k < 3; ++k)
      c[k][m] = xyz[k];
    c[3][m] = std::hypot(xyz[0], xyz[1]);  // H = sqrt(X² + Y²)
  }
};

struct Completeness {
  int minutes = 0;
  std::array<int, 24> hourly{};
};

struct EstimateSeries {
  std::vector<EstimateRow> rows;
};

struct ReportData {
  std::int64_t day = 0;
  TimeNs start = 0, end = 0, history_start = 0;
  Vectors sensor1, sensor2, reference;
  std::array<Vectors, 2> residual;  // sensor − reference
  std::array<std::vector<double>, 6> axis_residual;
  std::vector<double> tmp1, tmp2;
  Completeness moura, ref;
  std::size_t comparisons = 0;
  std::map<std::string, EstimateSeries> day_estimates, history_estimates;
  std::vector<StormRow> storms;
  std::vector<KIndexRow> kindex;  // the day's intervals, by source then start
  std::vector<std::string> axes, reasons;
  std::map<std::string, std::map<std::string, std::int64_t>> suppressed;  // [reason][axis]
  std::vector<std::int64_t> transmission_errors;                          // per axis
};

int minute_of(TimeNs t, TimeNs start) {
  return static_cast<int>(floor_div(t - start, kNsPerMinute));
}

void read_data(Store& store, const ReportOptions& o, ReportData& d) {
  d.day = o.day;
  d.start = o.day * kNsPerDay;
  d.end = d.start + kNsPerDay;
  d.history_start = d.end - static_cast<TimeNs>(o.history_days) * kNsPerDay;
  d.tmp1.assign(kMinutesPerDay, kNaN);
  d.tmp2.assign(kMinutesPerDay, kNaN);
  for (auto& v : d.axis_residual)
    v.assign(kMinutesPerDay, kNaN);

  std::vector<bool> have_moura(kMinutesPerDay, false), have_ref(kMinutesPerDay, false);
  for (const MinuteRow& m : store.minutes(o.station, d.start, d.end)) {
    const int i = minute_of(m.time, d.start);
    if (i < 0 || i >= kMinutesPerDay) continue;
    const auto ui = static_cast<std::size_t>(i);
    d.sensor1.set(i, m.b1);
    d.sensor2.set(i, m.b2);
    d.tmp1[ui] = m.tmp1;
    d.tmp2[ui] = m.tmp2;
    // A MOURA minute is present when one sensor at least has its whole vector.
    have_moura[ui] = complete(m.b1) || complete(m.b2);
  }
  for (const ReferenceRow& r : store.reference_minutes(o.observatory, d.start, d.end)) {
    const int i = minute_of(r.time, d.start);
    if (i < 0 || i >= kMinutesPerDay) continue;
    const std::array<double, 3> xyz{r.x, r.y, r.z};
    d.reference.set(i, xyz);
    have_ref[static_cast<std::size_t>(i)] = complete(xyz);
  }
  for (int i = 0; i < kMinutesPerDay; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    for (std::size_t k = 0; k < 4; ++k) {
      d.residual[0].c[k][ui] = d.sensor1.c[k][ui] - d.reference.c[k][ui];
      d.residual[1].c[k][ui] = d.sensor2.c[k][ui] - d.reference.c[k][ui];
    }
    if (have_moura[ui]) {
      ++d.moura.minutes;
      ++d.moura.hourly[ui / 60];
    }
    if (have_ref[ui]) {
      ++d.ref.minutes;
      ++d.ref.hourly[ui / 60];
    }
  }
  for (const ComparisonRow& c : store.comparisons(o.station, d.start, d.end)) {
    const int i = minute_of(c.time, d.start);
    if (i < 0 || i >= kMinutesPerDay) continue;
    ++d.comparisons;
    for (std::size_t a = 0; a < 6; ++a)
      d.axis_residual[a][static_cast<std::size_t>(i)] = c.residual[a];
  }

  d.axes.assign(kAxisNames.begin(), kAxisNames.end());
  for (const EstimateRow& e : store.estimates(o.station, d.history_start, d.end)) {
    if (std::find(d.axes.begin(), d.axes.end(), e.axis) == d.axes.end()) d.axes.push_back(e.axis);
    d.history_estimates[e.axis].rows.push_back(e);
    if (e.time >= d.start) d.day_estimates[e.axis].rows.push_back(e);
  }
  d.storms = store.storms(o.station, d.start, d.end);
  d.kindex = store.kindex(o.station, d.start, d.end);

  const auto sup = store.suppressions(o.station, o.day, o.day);
  d.reasons.assign(kReasons.begin(), kReasons.end());
  std::set<std::string> other_reasons;
  for (const auto& [axis, reason, count] : sup) {
    if (std::find(d.axes.begin(), d.axes.end(), axis) == d.axes.end()) d.axes.push_back(axis);
    if (std::find(kReasons.begin(), kReasons.end(), reason) == kReasons.end()) other_reasons.insert(reason);
    d.suppressed[reason][axis] += count;
  }
  d.reasons.insert(d.reasons.end(), other_reasons.begin(), other_reasons.end());
  for (const std::string& axis : d.axes) {
    std::int64_t n = 0;
    for (const std::string& reason : d.reasons)
      if (reason != "saturated") n += d.suppressed[reason][axis];
    d.transmission_errors.push_back(n);
  }
}

double ppm(double per_c) {
  return per_c * 1e6;
}

// The band drawn about an estimate: the adopted ΔOFFSET ± its total 1σ (statistical and systematic: the
// joint fit's, or a fallback's with the lab ΔGAIN's σ aliased in, docs/comparison.md), else, where no
// finite total was assessed (a row stored before schema 2, a fallback without the joint fit's minutes),
// the regression ± its standard error, which is statistical only and says so ("statistical").
struct Band {
  double centre = kNaN, sigma = kNaN;
  const char* kind = "none";
};
Band band_of(const EstimateRow& e) {
  if (std::isfinite(e.new_per_c) && std::isfinite(e.sigma_per_c))
    return {e.new_per_c, e.sigma_per_c, "total"};
  if (std::isfinite(e.per_c) && std::isfinite(e.stderr_per_c))
    return {e.per_c, e.stderr_per_c, "statistical"};
  return {};
}

json estimates_json(const std::map<std::string, EstimateSeries>& by_axis,
                    const std::vector<std::string>& axes) {
  json out = json::object();
  for (const std::string& axis : axes) {
    json time = json::array(), eq22 = json::array(), reg = json::array(), se = json::array(),
         low = json::array(), high = json::array(), bias = json::array(), span = json::array(),
         n = json::array(), status = json::array(), adopted = json::array(), source = json::array(),
         sigma = json::array(), sigma_stat = json::array(), sigma_sys = json::array(), kind = json::array();
    const auto it = by_axis.find(axis);
    if (it != by_axis.end())
      for (const EstimateRow& e : it->second.rows) {
        time.push_back(seconds_of(e.time));
        eq22.push_back(jnum(e.eq22_ppm_per_c, kPpmDecimals));
        reg.push_back(jnum(ppm(e.per_c), kPpmDecimals));
        se.push_back(jnum(ppm(e.stderr_per_c), kPpmDecimals));
        const Band b = band_of(e);
        const double c = round_to(ppm(b.centre), kPpmDecimals), w = round_to(ppm(b.sigma), kPpmDecimals);
        low.push_back(jnum(c - w, kPpmDecimals));
        high.push_back(jnum(c + w, kPpmDecimals));
        kind.push_back(b.kind);
        adopted.push_back(jnum(ppm(std::isfinite(e.new_per_c) ? e.new_per_c : e.per_c), kPpmDecimals));
        source.push_back(e.source);
        sigma.push_back(jnum(ppm(e.sigma_per_c), kPpmDecimals));
        sigma_stat.push_back(jnum(ppm(e.sigma_statistical_per_c), kPpmDecimals));
        sigma_sys.push_back(jnum(ppm(e.sigma_systematic_per_c), kPpmDecimals));
        bias.push_back(jnum(e.bias_nt, kNtDecimals));
        span.push_back(jnum(e.temperature_span_c, kCDecimals));
        n.push_back(e.n);
        status.push_back(e.status);
      }
    out[axis] = {{"time", time},
                 {"eq22_ppm_per_c", eq22},
                 {"regression_ppm_per_c", reg},
                 {"stderr_ppm_per_c", se},
                 {"adopted_ppm_per_c", adopted},
                 {"source", source},
                 {"sigma_ppm_per_c", sigma},
                 {"sigma_statistical_ppm_per_c", sigma_stat},
                 {"sigma_systematic_ppm_per_c", sigma_sys},
                 {"band_low_ppm_per_c", low},
                 {"band_high_ppm_per_c", high},
                 {"band_kind", kind},
                 {"bias_nt", bias},
                 {"temperature_span_c", span},
                 {"n", n},
                 {"status", status}};
  }
  return out;
}

// One line: which terms the data of the latest estimates could not tell apart (the joint fit's verdicts).
std::string separability_line(const ReportData& d) {
  std::vector<std::string> not_separated, separated;
  double lo = 1, hi = 0;
  for (const std::string& axis : d.axes) {
    const auto it = d.history_estimates.find(axis);
    if (it == d.history_estimates.end() || it->second.rows.empty()) continue;
    const EstimateRow& e = it->second.rows.back();
    if (e.source != "joint_fit" || e.verdict.empty()) continue;
    if (e.gain_separable) {
      separated.push_back(axis);
      continue;
    }
    not_separated.push_back(axis);
    if (std::isfinite(e.offset_gain_correlation)) {
      lo = std::min(lo, std::abs(e.offset_gain_correlation));
      hi = std::max(hi, std::abs(e.offset_gain_correlation));
    }
  }
  if (not_separated.empty() && separated.empty())
    return "Not assessed: no joint fit among the latest estimates (it needs 3 days of minutes).";
  const auto list = [](const std::vector<std::string>& v) {
    std::string out;
    for (std::size_t i = 0; i < v.size(); ++i)
      out += (i == 0 ? "" : i + 1 == v.size() ? " and " : ", ") + v[i];
    return out;
  };
  if (not_separated.empty())
    return fmt::format("The data separate ΔOFFSET from ΔGAIN on {}.", list(separated));
  std::string line = fmt::format(
      "The data could not separate ΔOFFSET from ΔGAIN on {} (|ρ| {}): read each as the axis' total thermal "
      "coefficient, with ΔGAIN the lab's value and its uncertainty in the band",
      list(not_separated), lo < hi ? fmt::format("{:.3f}–{:.3f}", lo, hi) : fmt::format("{:.3f}", hi));
  if (!separated.empty()) line += fmt::format("; they do on {}", list(separated));
  return line + ".";
}

json time_or_null(TimeNs t) {
  return t == 0 ? json(nullptr) : json(format_iso8601(t));
}
json seconds_or_null(TimeNs t) {
  return t == 0 ? json(nullptr) : json(seconds_of(t));
}

json completeness_json(const Completeness& c) {
  json hourly = json::array(), fraction = json::array();
  for (int n : c.hourly) {
    hourly.push_back(n);
    fraction.push_back(round_to(n / 60.0, kFractionDecimals));
  }
  return {{"minutes", c.minutes},
          {"fraction", round_to(c.minutes / static_cast<double>(kMinutesPerDay), kFractionDecimals)},
          {"hourly_minutes", hourly},
          {"hourly_fraction", fraction}};
}

// The latest estimate of each axis up to the day's end (what an operator wants first).
json latest_estimates(const ReportData& d) {
  json out = json::object();
  for (const std::string& axis : d.axes) {
    const auto it = d.history_estimates.find(axis);
    if (it == d.history_estimates.end() || it->second.rows.empty()) continue;
    const EstimateRow& e = it->second.rows.back();
    out[axis] = {{"time", format_iso8601(e.time)},
                 {"eq22_ppm_per_c", jnum(e.eq22_ppm_per_c, kPpmDecimals)},
                 {"regression_ppm_per_c", jnum(ppm(e.per_c), kPpmDecimals)},
                 {"stderr_ppm_per_c", jnum(ppm(e.stderr_per_c), kPpmDecimals)},
                 {"source", e.source},
                 {"adopted_ppm_per_c", jnum(ppm(e.new_per_c), kPpmDecimals)},
                 {"sigma_ppm_per_c", jnum(ppm(e.sigma_per_c), kPpmDecimals)},
                 {"sigma_statistical_ppm_per_c", jnum(ppm(e.sigma_statistical_per_c), kPpmDecimals)},
                 {"sigma_systematic_ppm_per_c", jnum(ppm(e.sigma_systematic_per_c), kPpmDecimals)},
                 {"verdict", e.verdict},
                 {"status", e.status}};
  }
  return out;
}

// The day's K index per source (docs/report.md): the eight intervals (null where none), the daily sum and Ak
// (the mean of the eight ak) when all eight are final, the day's largest K and its G (NOAA).
std::vector<std::string> kindex_sources(const ReportData& d) {
  std::vector<std::string> out;
  for (const KIndexRow& r : d.kindex)
    if (std::find(out.begin(), out.end(), r.source) == out.end()) out.push_back(r.source);
  return out;
}

json kindex_json(const ReportData& d) {
  json out = json::array();
  for (const std::string& source : kindex_sources(d)) {
    json k = json::array(), range = json::array(), provisional = json::array();
    for (int i = 0; i < 8; ++i) {
      k.push_back(nullptr);
      range.push_back(nullptr);
      provisional.push_back(nullptr);
    }
    std::vector<KInterval> finals;
    double k9 = kNaN;
    int max_k = -1, intervals = 0;
    for (const KIndexRow& r : d.kindex) {
      if (r.source != source) continue;
      const auto i = static_cast<std::size_t>(floor_div(r.start - d.start, kKIntervalNs));
      if (i >= 8) continue;
      k[i] = r.k;
      range[i] = jnum(r.range_nt, kNtDecimals);
      provisional[i] = r.provisional;
      k9 = r.k9_nt;
      max_k = std::max(max_k, r.k);
      ++intervals;
      if (!r.provisional)
        finals.push_back({r.start, r.k, r.range_nt, r.range_x_nt, r.range_y_nt, r.minutes, false});
    }
    json sum = nullptr, ak = nullptr;
    if (finals.size() == 8) {
      const std::vector<KDay> days = k_days(finals);
      if (days.size() == 1 && days[0].sum) sum = *days[0].sum;
      if (days.size() == 1 && days[0].ak) ak = round_to(*days[0].ak, 1);
    }
    out.push_back({{"source", source},
                   {"k9_nt", jnum(k9, kNtDecimals)},
                   {"k", k},
                   {"range_nt", range},
                   {"provisional", provisional},
                   {"intervals", intervals},
                   {"final_intervals", finals.size()},
                   {"sum", sum},
                   {"ak", ak},
                   {"max_k", max_k < 0 ? json(nullptr) : json(max_k)},
                   {"g", max_k < 0 ? json(nullptr) : json(g_scale(max_k))}});
  }
  return out;
}

json kindex_max(const ReportData& d) {
  int m = -1;
  for (const KIndexRow& r : d.kindex)
    m = std::max(m, r.k);
  return m < 0 ? json(nullptr) : json(m);
}

json report_json(const ReportOptions& o, const ReportData& d) {
  json time = json::array();
  for (int i = 0; i < kMinutesPerDay; ++i)
    time.push_back(seconds_of(d.start + i * kNsPerMinute));
  json field = json::object(), residual = json::object();
  for (std::size_t k = 0; k < 4; ++k) {
    field[kComponents[k]] = {{"sensor1", jarray(d.sensor1.c[k], kNtDecimals)},
                             {"sensor2", jarray(d.sensor2.c[k], kNtDecimals)},
                             {"reference", jarray(d.reference.c[k], kNtDecimals)}};
    residual[kComponents[k]] = {{"sensor1", jarray(d.residual[0].c[k], kNtDecimals)},
                                {"sensor2", jarray(d.residual[1].c[k], kNtDecimals)}};
  }
  json axis_residual = json::object();
  for (std::size_t a = 0; a < 6; ++a)
    axis_residual[kAxisNames[a]] = jarray(d.axis_residual[a], kNtDecimals);

  json storms = json::array();
  for (const StormRow& s : d.storms)
    storms.push_back(
        {{"source", s.source},
         {"onset", format_iso8601(s.onset)},
         {"minimum_time", time_or_null(s.minimum_time)},
         {"end", time_or_null(s.end)},
         {"onset_s", seconds_of(s.onset)},
         {"minimum_s", seconds_or_null(s.minimum_time)},
         {"end_s", seconds_or_null(s.end)},
         {"delta_h_nt", jnum(s.delta_h_nt, kNtDecimals)},  // observed (null for a storm stored by schema 1)
         {"delta_h_scaled_nt", jnum(s.delta_h_scaled_nt, kNtDecimals)},  // Dst-equivalent: the class's
         {"class", s.storm_class},
         {"sudden_commencement", time_or_null(s.sudden_commencement)},
         {"sudden_commencement_s", seconds_or_null(s.sudden_commencement)},
         {"sudden_commencement_nt",
          s.sudden_commencement == 0 ? json(nullptr) : jnum(s.sudden_commencement_nt, kNtDecimals)}});

  json kindex = kindex_json(d);

  json counts = json::object();
  std::int64_t total = 0;
  for (const std::string& reason : d.reasons) {
    json per_axis = json::array();
    const auto it = d.suppressed.find(reason);
    for (const std::string& axis : d.axes) {
      std::int64_t n = 0;
      if (it != d.suppressed.end()) {
        const auto jt = it->second.find(axis);
        if (jt != it->second.end()) n = jt->second;
      }
      per_axis.push_back(n);
    }
    counts[reason] = per_axis;
  }
  for (std::int64_t n : d.transmission_errors)
    total += n;

  std::size_t estimates = 0;
  for (const auto& [axis, s] : d.day_estimates)
    estimates += s.rows.size();

  json j;
  j["schema"] = kReportSchema;
  j["generated_by"] = std::string("moura ") + kVersion;
  j["station"] = o.station;
  j["observatory"] = o.observatory;
  j["date"] = date_text(d.day);
  j["start"] = format_iso8601(d.start);
  j["end"] = format_iso8601(d.end);
  j["history_days"] = o.history_days;
  j["history_start"] = format_iso8601(d.history_start);
  j["summary"] = {{"moura_minutes", d.moura.minutes},
                  {"reference_minutes", d.ref.minutes},
                  {"moura_completeness",
                   round_to(d.moura.minutes / static_cast<double>(kMinutesPerDay), kFractionDecimals)},
                  {"reference_completeness",
                   round_to(d.ref.minutes / static_cast<double>(kMinutesPerDay), kFractionDecimals)},
                  {"comparisons", d.comparisons},
                  {"estimates", estimates},
                  {"storms", d.storms.size()},
                  {"kindex_max", kindex_max(d)},
                  {"suppressed_frames", total},
                  {"latest_estimates", latest_estimates(d)},
                  {"separability", separability_line(d)}};
  j["day"] = {{"time", time},
              {"field", field},
              {"residual", residual},
              {"axis_residual", axis_residual},
              {"temperature", {{"tmp1", jarray(d.tmp1, kCDecimals)}, {"tmp2", jarray(d.tmp2, kCDecimals)}}}};
  j["estimates"] = {{"day", estimates_json(d.day_estimates, d.axes)},
                    {"history", estimates_json(d.history_estimates, d.axes)}};
  j["storms"] = storms;
  j["kindex"] = kindex;
  j["suppressions"] = {{"axes", d.axes},
                       {"reasons", d.reasons},
                       {"counts", counts},
                       {"transmission_errors", d.transmission_errors},
                       {"total", total}};
  j["completeness"] = {{"moura", completeness_json(d.moura)}, {"reference", completeness_json(d.ref)}};
  return j;
}

// ---- CSV: one file per table, the numbers of report.json (same rounding) ----

std::string minutes_csv(const ReportData& d) {
  std::string out = "time_utc";
  for (const char* stream : {"s1", "s2", "ref"})
    for (const char* c : {"x", "y", "z", "h"})
      out += fmt::format(",{}_{}", stream, c);
  for (const char* stream : {"res1", "res2"})
    for (const char* c : {"x", "y", "z", "h"})
      out += fmt::format(",{}_{}", stream, c);
  for (const char* a : kAxisNames)
    out += fmt::format(",r_{}", a);
  out += ",tmp1,tmp2\n";
  for (int i = 0; i < kMinutesPerDay; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    out += format_iso8601(d.start + i * kNsPerMinute);
    for (const Vectors* v : {&d.sensor1, &d.sensor2, &d.reference, &d.residual[0], &d.residual[1]})
      for (std::size_t k = 0; k < 4; ++k)
        out += "," + cnum(v->c[k][ui], kNtDecimals);
    for (const auto& a : d.axis_residual)
      out += "," + cnum(a[ui], kNtDecimals);
    out += "," + cnum(d.tmp1[ui], kCDecimals) + "," + cnum(d.tmp2[ui], kCDecimals) + "\n";
  }
  return out;
}

std::string estimates_csv(const ReportData& d) {
  std::string out =
      "time_utc,axis,eq22_ppm_per_c,regression_ppm_per_c,stderr_ppm_per_c,bias_nt,temperature_span_c,n,"
      "status,in_day,source,adopted_ppm_per_c,sigma_ppm_per_c,sigma_statistical_ppm_per_c,"
      "sigma_systematic_ppm_per_c\n";
  for (const std::string& axis : d.axes) {
    const auto it = d.history_estimates.find(axis);
    if (it == d.history_estimates.end()) continue;
    for (const EstimateRow& e : it->second.rows)
      out += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", format_iso8601(e.time),
                         csv_text(axis), cnum(e.eq22_ppm_per_c, kPpmDecimals),
                         cnum(ppm(e.per_c), kPpmDecimals), cnum(ppm(e.stderr_per_c), kPpmDecimals),
                         cnum(e.bias_nt, kNtDecimals), cnum(e.temperature_span_c, kCDecimals), e.n,
                         csv_text(e.status), e.time >= d.start ? 1 : 0, csv_text(e.source),
                         cnum(ppm(e.new_per_c), kPpmDecimals), cnum(ppm(e.sigma_per_c), kPpmDecimals),
                         cnum(ppm(e.sigma_statistical_per_c), kPpmDecimals),
                         cnum(ppm(e.sigma_systematic_per_c), kPpmDecimals));
  }
  return out;
}

std::string suppressions_csv(const ReportData& d) {
  std::string out = "axis";
  for (const std::string& r : d.reasons)
    out += "," + csv_text(r);
  out += ",transmission_errors\n";
  for (std::size_t a = 0; a < d.axes.size(); ++a) {
    out += csv_text(d.axes[a]);
    for (const std::string& r : d.reasons) {
      std::int64_t n = 0;
      const auto it = d.suppressed.find(r);
      if (it != d.suppressed.end()) {
        const auto jt = it->second.find(d.axes[a]);
        if (jt != it->second.end()) n = jt->second;
      }
      out += fmt::format(",{}", n);
    }
    out += fmt::format(",{}\n", d.transmission_errors[a]);
  }
  return out;
}

std::string completeness_csv(const ReportData& d) {
  std::string out = "hour,moura_minutes,moura_fraction,reference_minutes,reference_fraction\n";
  for (std::size_t h = 0; h < 24; ++h)
    out += fmt::format("{},{},{},{},{}\n", h, d.moura.hourly[h],
                       cnum(d.moura.hourly[h] / 60.0, kFractionDecimals), d.ref.hourly[h],
                       cnum(d.ref.hourly[h] / 60.0, kFractionDecimals));
  out += fmt::format("day,{},{},{},{}\n", d.moura.minutes,
                     cnum(d.moura.minutes / static_cast<double>(kMinutesPerDay), kFractionDecimals),
                     d.ref.minutes,
                     cnum(d.ref.minutes / static_cast<double>(kMinutesPerDay), kFractionDecimals));
  return out;
}

std::string storms_csv(const ReportData& d) {
  std::string out =
      "source,onset,minimum_time,end,delta_h_nt,class,sudden_commencement,sudden_commencement_nt,"
      "delta_h_scaled_nt\n";
  const auto t = [](TimeNs v) { return v == 0 ? std::string() : format_iso8601(v); };
  for (const StormRow& s : d.storms)
    out += fmt::format("{},{},{},{},{},{},{},{},{}\n", csv_text(s.source), format_iso8601(s.onset),
                       t(s.minimum_time), t(s.end), cnum(s.delta_h_nt, kNtDecimals), csv_text(s.storm_class),
                       t(s.sudden_commencement),
                       s.sudden_commencement == 0 ? "" : cnum(s.sudden_commencement_nt, kNtDecimals),
                       cnum(s.delta_h_scaled_nt, kNtDecimals));
  return out;
}

std::string kindex_csv(const ReportData& d) {
  std::string out = "source,start,k,range_nt,provisional,minutes,k9_nt,ak,g\n";
  for (const KIndexRow& r : d.kindex)
    out += fmt::format("{},{},{},{},{},{},{},{},{}\n", csv_text(r.source), format_iso8601(r.start), r.k,
                       cnum(r.range_nt, kNtDecimals), r.provisional ? 1 : 0, r.minutes,
                       cnum(r.k9_nt, kNtDecimals), r.ak, r.g);
  return out;
}

// ---- HTML: the embedded template with uPlot, the page's script and the data inline ----

std::string page_html(const ReportOptions& o, const ReportData& d, const std::string& data) {
  const std::string title =
      html_escape(fmt::format("MOURA {} — {} against {}", date_text(d.day), o.station, o.observatory));
  const std::map<std::string_view, std::string> values{
      {"TITLE", title},
      {"UPLOT_CSS", inline_safe(report_assets::uplot_css())},
      {"REPORT_CSS", inline_safe(report_assets::report_css())},
      {"UPLOT_JS", inline_safe(report_assets::uplot_js())},
      {"REPORT_JS", inline_safe(report_assets::report_js())},
      {"DATA", inline_safe(data)}};
  const std::string_view tpl = report_assets::page_html();
  std::string out;
  out.reserve(tpl.size() + data.size() + 80'000);
  std::size_t at = 0;
  while (true) {
    const std::size_t open = tpl.find("{{", at);
    if (open == std::string_view::npos) break;
    const std::size_t close = tpl.find("}}", open);
    if (close == std::string_view::npos) break;
    const auto it = values.find(tpl.substr(open + 2, close - open - 2));
    out.append(tpl.substr(at, open - at));
    if (it != values.end())
      out += it->second;
    else
      out.append(tpl.substr(open, close + 2 - open));
    at = close + 2;
  }
  out.append(tpl.substr(at));
  return out;
}

}  // namespace

ReportOutcome write_report(Store& store, const ReportOptions& o) {
  ReportOutcome r;
  const auto fail = [&](std::string why, bool bad_input) {
    r.ok = false;
    r.bad_input = bad_input;
    r.error = std::move(why);
    return r;
  };
  if (o.station.empty()) return fail("no station given", true);
  if (o.observatory.empty()) return fail("no observatory given", true);
  if (!representable_day(o.day) || !representable_day(o.day - o.history_days))
    return fail(fmt::format("day {} is out of range", o.day), true);
  if (o.history_days < 1 || o.history_days > 3660)
    return fail(fmt::format("history days {} not within 1 .. 3660", o.history_days), true);
  if (o.out_dir.empty()) return fail("no output folder given", true);

  ReportData d;
  read_data(store, o, d);
  if (d.moura.minutes == 0 && d.ref.minutes == 0 && d.comparisons == 0 && d.day_estimates.empty())
    return fail(fmt::format("{}: no data for station '{}' or observatory '{}' on {}", store.path(), o.station,
                            o.observatory, date_text(o.day)),
                true);

  std::error_code ec;
  std::filesystem::create_directories(o.out_dir, ec);
  if (ec) return fail(fmt::format("{}: cannot create the folder: {}", o.out_dir, ec.message()), false);

  const json j = report_json(o, d);
  const std::string json_doc = json_text(j, 1) + "\n";
  const std::string html = page_html(o, d, json_text(j));
  const std::filesystem::path dir(o.out_dir);
  const std::vector<std::pair<std::string, std::string>> files{
      {"report.json", json_doc},
      {"minutes.csv", minutes_csv(d)},
      {"estimates.csv", estimates_csv(d)},
      {"suppressions.csv", suppressions_csv(d)},
      {"completeness.csv", completeness_csv(d)},
      {"storms.csv", storms_csv(d)},
      {"kindex.csv", kindex_csv(d)},
      {"report.html", html},  // last: its presence says the rest is there
  };
  for (const auto& [name, text] : files) {
    const std::string path = (dir / name).string();
    if (auto err = write_file_atomically(path, text)) return fail(*err, false);
    if (name == "report.json")
      r.json = path;
    else if (name == "report.html")
      r.html = path;
    else
      r.csv.push_back(path);
  }

  r.ok = true;
  r.moura_minutes = static_cast<std::size_t>(d.moura.minutes);
  r.reference_minutes = static_cast<std::size_t>(d.ref.minutes);
  r.moura_completeness = d.moura.minutes / static_cast<double>(kMinutesPerDay);
  r.reference_completeness = d.ref.minutes / static_cast<double>(kMinutesPerDay);
  for (const auto& [axis, s] : d.day_estimates)
    r.estimates += s.rows.size();
  r.storms = d.storms.size();
  for (std::int64_t n : d.transmission_errors)
    r.suppressed_frames += n;
  r.page_bytes = html.size();
  return r;
}

}  // namespace moura
