// The storm flags of `moura storms` scored against the global indices (issue 14; docs/activity.md):
// for each year, `build/moura storms --json` on ESK's hourly means (../shared/data/activity/
// esk{YEAR}dhor.hor) against Kyoto's SYM-H of that year (bzip2, decompressed here at run time by
// Debian's `bzip2 -dc`: no libbz2 dependency) and Ebro's list of sudden commencements (SSC and SI).
//   build/bench/bench_activity_score [--moura PATH] [--data DIR] [--input minutes|hourly] [--years 2012,...]
//                                    [--storms-args "ARGS"] [--diagnose]
// --storms-args: more arguments of `moura storms`, given to the shell as they are (e.g. "--recovery-hold 3").
// --input minutes (the default): the hourly means as one-minute values on the line between hour
// centres (written to a temporary file); hourly: the .hor file as it is (the detector's warm-up
// counts 60 samples, so it flags nothing there: the figure says so).
//
// Storms of SYM-H: the runs of minutes at or below −50 nT, runs less than 12 h apart merged; each
// one's minimum (value, time). Intense: minimum ≤ −100 nT; moderate: ≤ −50 nT (the intense
// included).
// - found: a flag of class moderate or worse with its minimum_time within 12 h of SYM-H's minimum;
//   for the intense ones also whether that flag's minimum is within 3 h;
// - precision: of the flags moderate or worse, those with SYM-H ≤ −50 nT within 12 h of their
//   minimum_time;
// - commencements: a listed SC (SSC or SI) is found when a flag's sudden_commencement time is within
//   10 min of it; the median |error| of those found.
//   Hourly means cannot time an SC to 10 min (nor the detector see a rise over 5 minutes in them):
//   the hidden year's minute data can; the count within 60 min is printed beside it.
// - repeats: the flags moderate or worse whose minimum is within 12 h of the previous such flag's (a
//   storm cut into pieces counts once as a SYM-H storm but several times in the precision).
//
// Sudden commencements on a minute series (docs/activity.md "A minute series to develop on"): per year,
// the development series of bench/activity_dev_series.hpp (ESK's hourly means on the line between
// hours + sym_scale × SYM-H's sub-hourly part + a noise model of bays and pulsations), written as
// IAGA-2002 and given to `moura storms --json`; its `commencements` against the Ebro list:
// - found: a listed SC with a commencement within 10 min; the median |error| of those found;
// - false: commencements with no listed SC within 10 min (per year);
// - type: of the found, those whose SSC/SI agrees with Ebro's.
// The years the detector's defaults were chosen on (--tuned, default 2012,2013) are summed apart from
// the others. --sc-sym-scale S (default 1) and --no-sc-noise vary the series; --no-storms skips the
// storm-flag part.
// Exit 0 when every input was read; the figures are printed, not judged (a benchmark, not a test).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "bench/activity_dev_series.hpp"
#include "core/time.hpp"
#include "fusion/storm_detector.hpp"
#include "intermagnet/iaga2002.hpp"

namespace {

using moura::kNsPerMinute;
using moura::kNsPerSecond;
using moura::TimeNs;

constexpr TimeNs kHour = 3600 * kNsPerSecond;

std::string shell_quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s)
    q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// The standard output of a shell command; nullopt when it failed.
std::optional<std::string> run(const std::string& command) {
  FILE* p = ::popen(command.c_str(), "r");
  if (!p) return std::nullopt;
  std::string out;
  char buf[1 << 16];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0)
    out.append(buf, n);
  const int status = ::pclose(p);
  if (status != 0) return std::nullopt;
  return out;
}

struct Minute {
  TimeNs t;
  double v;
};

// SYM-H (and ASY-H, for the development series' noise model) of a Kyoto file.
std::optional<std::vector<Minute>> read_sym_h(const std::filesystem::path& bz2,
                                              std::vector<moura::bench::MinuteIndex>* with_asy = nullptr) {
  const auto text = run("bzip2 -dc " + shell_quoted(bz2.string()));
  if (!text) return std::nullopt;
  std::vector<Minute> out;
  int column = -1, asy = -1;
  moura::iaga::Sink sink;
  sink.on_header = [&](const moura::iaga::Header& h) {
    for (int i = 0; i < 4; ++i) {
      if (h.elements[static_cast<std::size_t>(i)] == "SYM-H") column = i;
      if (h.elements[static_cast<std::size_t>(i)] == "ASY-H") asy = i;
    }
  };
  sink.on_records = [&](std::span<const moura::iaga::Record> recs) {
    for (const auto& r : recs) {
      const double v = column >= 0 ? r.value[static_cast<std::size_t>(column)] : std::nan("");
      out.push_back({r.time, v});
      if (with_asy)
        with_asy->push_back({r.time, v, asy >= 0 ? r.value[static_cast<std::size_t>(asy)] : std::nan("")});
    }
  };
  const auto r = moura::iaga::parse_text(*text, bz2.string(), sink);
  if (!r || column < 0) {
    fmt::print(stderr, "{}: {}\n", bz2.string(), r ? "no SYM-H column" : r.error->to_string());
    return std::nullopt;
  }
  return out;
}

// The hourly means (centred on hh:30) as one-minute values on the line between consecutive hours,
// written as IAGA-2002: the storm detector counts minutes (its warm-up is 60 of them), so the
// hourly file as it is gives it nothing to warm up on. Missing where either hour is.
std::string esk_minute_header(const std::string& source) {
  const auto line = [](const std::string& label, const std::string& value) {
    return fmt::format(" {:<23}{:<45}|\n", label, value);
  };
  std::string text =
      line("Format", "IAGA-2002") + line("Source of Data", source) + line("Station Name", "Eskdalemuir") +
      line("IAGA CODE", "ESK") + line("Geodetic Latitude", "55.300") + line("Geodetic Longitude", "356.800") +
      line("Elevation", "245") + line("Reported", "XYZF") + line("Sensor Orientation", "HDZF") +
      line("Digital Sampling", "1 hour") + line("Data Interval Type", "1-minute (from hourly means)") +
      line("Data Type", "definitive");
  return text + moura::iaga::standard_column_line("ESK", {"X", "Y", "Z", "F"}, 4) + "\n";
}

bool write_minutes_from_hours(const std::filesystem::path& hor, const std::filesystem::path& out) {
  moura::iaga::File f;
  if (const auto r = moura::iaga::read_file(hor.string(), f); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return false;
  }
  std::string text = esk_minute_header("BGS hourly means, interpolated");
  std::vector<moura::iaga::Record> minutes;
  for (std::size_t i = 0; i + 1 < f.records.size(); ++i) {
    const auto& a = f.records[i];
    const auto& b = f.records[i + 1];
    const auto steps = (b.time - a.time) / kNsPerMinute;
    for (TimeNs m = 0; m < steps; ++m) {
      moura::iaga::Record r;
      r.time = a.time + m * kNsPerMinute;
      const double w = static_cast<double>(m) / static_cast<double>(steps);
      for (std::size_t c = 0; c < 4; ++c) {
        const bool ok =
            a.gap[c] == moura::iaga::Gap::present && b.gap[c] == moura::iaga::Gap::present && steps == 60;
        r.value[c] = ok ? std::round(((1 - w) * a.value[c] + w * b.value[c]) * 100) / 100 : 99999.0;
        r.gap[c] = ok ? moura::iaga::Gap::present : moura::iaga::Gap::missing;
      }
      minutes.push_back(r);
    }
  }
  moura::iaga::Header h;
  h.layout.columns = 4;
  moura::iaga::append_records(text, h, minutes, "\n");
  std::ofstream(out, std::ios::binary) << text;
  return static_cast<bool>(std::ofstream(out, std::ios::app));
}

// The development series of the year (bench/activity_dev_series.hpp) as IAGA-2002 minutes.
bool write_dev_series(const std::filesystem::path& hor, const std::vector<moura::bench::MinuteIndex>& index,
                      const moura::bench::DevSeriesOptions& o, const std::filesystem::path& out) {
  moura::iaga::File f;
  if (const auto r = moura::iaga::read_file(hor.string(), f); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return false;
  }
  std::vector<moura::bench::HourlyXyz> hours;
  for (const auto& r : f.records) {
    const auto v = [&](std::size_t c) {
      return r.gap[c] == moura::iaga::Gap::present ? r.value[c] : std::nan("");
    };
    hours.push_back({r.time, v(0), v(1), v(2)});
  }
  std::string text = esk_minute_header("development series: ESK hourly + SYM-H minutes + noise");
  std::vector<moura::iaga::Record> minutes;
  for (const moura::bench::DevMinute& d : moura::bench::dev_series(hours, index, o)) {
    moura::iaga::Record r;
    r.time = d.t;
    const std::array<double, 4> v{d.x, d.y, d.z, std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z)};
    for (std::size_t c = 0; c < 4; ++c) {
      const bool ok = std::isfinite(v[c]);
      r.value[c] = ok ? std::round(v[c] * 100) / 100 : 99999.0;
      r.gap[c] = ok ? moura::iaga::Gap::present : moura::iaga::Gap::missing;
    }
    minutes.push_back(r);
  }
  moura::iaga::Header h;
  h.layout.columns = 4;
  moura::iaga::append_records(text, h, minutes, "\n");
  std::ofstream(out, std::ios::binary) << text;
  return static_cast<bool>(std::ofstream(out, std::ios::app));
}

struct Storm {
  TimeNs minimum_time;
  double minimum;
};

std::vector<Storm> sym_h_storms(const std::vector<Minute>& sym) {
  std::vector<Storm> storms;
  TimeNs last_below = std::numeric_limits<TimeNs>::min() / 2;
  for (const Minute& m : sym) {
    if (!(m.v <= -50)) continue;
    if (storms.empty() || m.t - last_below > 12 * kHour) storms.push_back({m.t, m.v});
    if (m.v < storms.back().minimum) storms.back() = {m.t, m.v};
    last_below = m.t;
  }
  return storms;
}

// SYM-H's lowest value in [t − w, t + w] (minutes in time order).
double lowest(const std::vector<Minute>& sym, TimeNs t, TimeNs w) {
  auto it =
      std::lower_bound(sym.begin(), sym.end(), t - w, [](const Minute& m, TimeNs x) { return m.t < x; });
  double lo = std::numeric_limits<double>::infinity();
  for (; it != sym.end() && it->t <= t + w; ++it)
    if (!std::isnan(it->v)) lo = std::min(lo, it->v);
  return lo;
}

struct ListedSc {
  TimeNs t;
  std::string type;  // SSC or SI (the last column)
};

std::vector<ListedSc> read_sc_list(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<ListedSc> out;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    int y, mo, d, h;
    double min;
    if (!(s >> y >> mo >> d >> h >> min) || y < 1900) continue;
    const auto day = moura::days_from_civil({y, static_cast<unsigned>(mo), static_cast<unsigned>(d)});
    if (!day) continue;
    std::string type, w;
    while (s >> w)
      type = w;
    out.push_back(
        {*day * moura::kNsPerDay + h * kHour + static_cast<TimeNs>(std::llround(min * 60)) * kNsPerSecond,
         type});
  }
  return out;
}

struct Flag {
  TimeNs minimum_time;
  std::string storm_class;
  std::optional<TimeNs> sc;
};

bool moderate_or_worse(const Flag& f) {
  return f.storm_class != "weak";
}

struct Score {
  int intense = 0, intense_found = 0, intense_minimum_3h = 0;
  int moderate = 0, moderate_found = 0;
  int flags = 0, flags_true = 0, flags_repeat = 0;
  int sc = 0, sc_found_10min = 0, sc_found_60min = 0;
  std::vector<double> sc_errors_s;
};

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

void print(const std::string& label, const Score& s) {
  fmt::print(
      "{:<6} intense found {}/{}, minimum within 3 h {}/{}; moderate (≤ −50 nT) found {}/{} ({:.0f} %); "
      "precision {}/{} = {:.3f} ({} repeats); SC within 10 min {}/{} (median error {} s), within 60 min "
      "{}/{}\n",
      label, s.intense_found, s.intense, s.intense_minimum_3h, s.intense, s.moderate_found, s.moderate,
      s.moderate ? 100.0 * s.moderate_found / s.moderate : 0.0, s.flags_true, s.flags,
      s.flags ? static_cast<double>(s.flags_true) / s.flags : 0.0, s.flags_repeat, s.sc_found_10min, s.sc,
      s.sc_errors_s.empty() ? std::string("-") : fmt::format("{:.0f}", median(s.sc_errors_s)),
      s.sc_found_60min, s.sc);
}

struct ScScore {
  int listed = 0, found = 0, false_ones = 0, detections = 0, type_right = 0;
  std::vector<double> errors_s;
  void add(const ScScore& o) {
    listed += o.listed;
    found += o.found;
    false_ones += o.false_ones;
    detections += o.detections;
    type_right += o.type_right;
    errors_s.insert(errors_s.end(), o.errors_s.begin(), o.errors_s.end());
  }
};

void print_sc(const std::string& label, const ScScore& s, int years) {
  fmt::print(
      "{:<16} SC within 10 min {}/{} ({:.0f} %), median |error| {} s; false {} ({:.1f} a year) of {} "
      "commencements; type (SSC/SI) as Ebro's {}/{}\n",
      label, s.found, s.listed, s.listed ? 100.0 * s.found / s.listed : 0.0,
      s.errors_s.empty() ? std::string("-") : fmt::format("{:.0f}", median(s.errors_s)), s.false_ones,
      years ? static_cast<double>(s.false_ones) / years : 0.0, s.detections, s.type_right, s.found);
}

// `moura storms --json` on the development series of each year; its commencements against Ebro's.
bool score_commencements(const std::string& binary, const std::filesystem::path& data,
                         const std::filesystem::path& tmp, const std::vector<int>& years,
                         const std::vector<int>& tuned, moura::bench::DevSeriesOptions dev) {
  fmt::print(
      "commencements: {} storms --json on the development series (ESK hourly + {:.2f} × SYM-H's "
      "sub-hourly part{}), against Ebro's SC list\n",
      binary, dev.sym_scale, dev.noise ? " + bays and pulsations" : ", no noise");
  ScScore tuned_total, other_total;
  int n_tuned = 0, n_other = 0;
  for (const int year : years) {
    std::vector<moura::bench::MinuteIndex> index;
    if (!read_sym_h(data / fmt::format("SYM-{}.dat.txt.bz2", year), &index)) return false;
    dev.seed = static_cast<std::uint64_t>(year);
    const auto input = tmp / fmt::format("esk{}dev.min", year);
    if (!write_dev_series(data / fmt::format("esk{}dhor.hor", year), index, dev, input)) return false;
    const auto json =
        run(shell_quoted(binary) + " storms --json --reference " + shell_quoted(input.string()));
    if (!json) {
      fmt::print(stderr, "{}: moura storms failed\n", year);
      return false;
    }
    const auto doc = nlohmann::json::parse(*json);
    struct Found {
      TimeNs t;
      std::string type;
    };
    std::vector<Found> got;
    for (const auto& c : doc["commencements"])
      got.push_back({*moura::parse_iso8601(c["time"].get<std::string>()), c["type"].get<std::string>()});
    const auto listed = read_sc_list(data / fmt::format("ssc_{}_d.txt", year));
    ScScore s;
    s.listed = static_cast<int>(listed.size());
    s.detections = static_cast<int>(got.size());
    for (const ListedSc& l : listed) {
      const Found* best = nullptr;
      for (const Found& g : got)
        if (!best || std::llabs(g.t - l.t) < std::llabs(best->t - l.t)) best = &g;
      if (best && std::llabs(best->t - l.t) <= 10 * kNsPerMinute) {
        ++s.found;
        s.errors_s.push_back(static_cast<double>(std::llabs(best->t - l.t)) / kNsPerSecond);
        s.type_right += best->type == l.type;
      }
    }
    for (const Found& g : got)
      s.false_ones += std::none_of(listed.begin(), listed.end(), [&](const ListedSc& l) {
        return std::llabs(g.t - l.t) <= 10 * kNsPerMinute;
      });
    const bool is_tuned = std::find(tuned.begin(), tuned.end(), year) != tuned.end();
    print_sc(fmt::format("{} ({})", year, is_tuned ? "tuned" : "untuned"), s, 1);
    (is_tuned ? tuned_total : other_total).add(s);
    ++(is_tuned ? n_tuned : n_other);
  }
  if (n_tuned) print_sc("tuned years", tuned_total, n_tuned);
  if (n_other) print_sc("untuned years", other_total, n_other);
  return true;
}

// --diagnose: the detector's own index beside SYM-H. The minute series of the year goes through a
// StormDetector of the default options (the --storms-args are not applied here), in this process; the
// UT-hour means of its Dst-equivalent ΔH (last_delta_h_nt × latitude_scale, once warmed up) against
// SYM-H's UT-hour means: correlation, the regression slope of ΔH on SYM-H (1 for an index that follows
// SYM-H; the observed ΔH's slope is 1/latitude_scale of it), the mean offset. The ceiling: the SYM-H
// storms whose own hourly mean reaches −50 nT within 3 h of the minute minimum (what a perfect hourly
// index classed at −50 nT could find). Then each missed storm: SYM-H's minimum, the index's lowest hour
// within 12 h, and the nearest flag of any class.
struct HourMeans {
  std::vector<double> sum, n;
  TimeNs start = 0;
  void add(TimeNs t, double v) {
    if (!std::isfinite(v)) return;
    const auto i = static_cast<std::size_t>((t - start) / kHour);
    if (i >= sum.size()) {
      sum.resize(i + 1, 0);
      n.resize(i + 1, 0);
    }
    sum[i] += v;
    n[i] += 1;
  }
  double at(std::size_t i) const { return i < n.size() && n[i] >= 30 ? sum[i] / n[i] : std::nan(""); }
};

struct AllFlag {
  TimeNs onset, minimum_time;
  std::optional<TimeNs> end;
  std::string storm_class;
  double scaled;
};

void diagnose(int year, const std::filesystem::path& minutes, const std::vector<Minute>& sym,
              const std::vector<AllFlag>& flags, std::optional<double> expectile) {
  moura::iaga::File f;
  if (const auto r = moura::iaga::read_file(minutes.string(), f); !r) {
    fmt::print(stderr, "{}\n", r.error->to_string());
    return;
  }
  const TimeNs start = moura::floor_div(sym.front().t, moura::kNsPerDay) * moura::kNsPerDay;
  HourMeans index{{}, {}, start}, symh{{}, {}, start};
  moura::StormDetectorOptions options{.source = "ESK"};
  if (expectile) options.baseline_expectile = *expectile;
  moura::StormDetector det(options);
  for (const auto& r : f.records) {
    det.push(r.time, r.value[0], r.value[1], r.value[2]);
    // The detector's sample is its median's centre, 2 minutes back.
    if (det.warmed_up()) index.add(r.time - 2 * kNsPerMinute, det.last_delta_h_nt() * det.latitude_scale());
  }
  for (const Minute& m : sym)
    symh.add(m.t, m.v);
  double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0, n = 0;
  for (std::size_t i = 0; i < symh.n.size(); ++i) {
    const double x = symh.at(i), y = index.at(i);
    if (!std::isfinite(x) || !std::isfinite(y)) continue;
    sx += x, sy += y, sxx += x * x, sxy += x * y, syy += y * y, n += 1;
  }
  const double cxx = sxx - sx * sx / n, cxy = sxy - sx * sy / n, cyy = syy - sy * sy / n;
  const auto storms = sym_h_storms(sym);
  int ceiling = 0;
  for (const Storm& st : storms) {
    const auto h = static_cast<std::size_t>((st.minimum_time - start) / kHour);
    double lo = std::numeric_limits<double>::infinity();
    for (std::size_t k = h >= 3 ? h - 3 : 0; k <= h + 3; ++k)
      if (std::isfinite(symh.at(k))) lo = std::min(lo, symh.at(k));
    ceiling += lo <= -50;
  }
  fmt::print(
      "{} diagnosis: the detector's hourly Dst-equivalent ΔH (× {:.3f}) against SYM-H's hourly mean: r = "
      "{:.3f}, slope {:.3f}, mean ΔH − SYM-H {:+.1f} nT ({} hours); SYM-H's own hourly mean ≤ −50 nT within "
      "3 h for {}/{} storms\n",
      year, det.latitude_scale(), cxy / std::sqrt(cxx * cyy), cxy / cxx, (sy - sx) / n, static_cast<long>(n),
      ceiling, storms.size());
  for (const Storm& st : storms) {
    const AllFlag* best = nullptr;
    for (const AllFlag& fl : flags)
      if (fl.storm_class != "weak" && std::llabs(fl.minimum_time - st.minimum_time) <= 12 * kHour &&
          (!best ||
           std::llabs(fl.minimum_time - st.minimum_time) < std::llabs(best->minimum_time - st.minimum_time)))
        best = &fl;
    const bool intense = st.minimum <= -100;
    if (best && (!intense || std::llabs(best->minimum_time - st.minimum_time) <= 3 * kHour)) continue;
    // The index's lowest hour within 12 h, SYM-H's lowest hourly mean.
    const auto h = static_cast<std::size_t>((st.minimum_time - start) / kHour);
    double lo = std::numeric_limits<double>::infinity(), sym_lo = lo;
    std::size_t at = h;
    for (std::size_t k = h >= 12 ? h - 12 : 0; k <= h + 12; ++k) {
      if (std::isfinite(index.at(k)) && index.at(k) < lo) lo = index.at(k), at = k;
      if (std::isfinite(symh.at(k))) sym_lo = std::min(sym_lo, symh.at(k));
    }
    // The nearest flag of any class: by its span (onset … end) holding the minimum, else by its minimum.
    const AllFlag* near = nullptr;
    std::string why = "no flag within 12 h";
    for (const AllFlag& fl : flags) {
      const bool holds = fl.onset <= st.minimum_time && st.minimum_time <= fl.end.value_or(INT64_MAX);
      if (holds || std::llabs(fl.minimum_time - st.minimum_time) <= 12 * kHour) {
        if (!near || holds) near = &fl;
      }
    }
    if (best) {
      why = fmt::format("found, minimum {:+.1f} h off",
                        static_cast<double>(best->minimum_time - st.minimum_time) / kHour);
    } else if (near) {
      why = fmt::format("nearest flag {} ({:.0f} nT) minimum {:+.1f} h off{}", near->storm_class,
                        near->scaled, static_cast<double>(near->minimum_time - st.minimum_time) / kHour,
                        near->onset <= st.minimum_time && st.minimum_time <= near->end.value_or(INT64_MAX)
                            ? ", inside it"
                            : "");
    }
    fmt::print(
        "  miss {} SYM-H {:.0f} nT (hourly {:.0f}); index lowest hour {:.0f} nT at {:+.0f} h; {}\n",
        moura::format_iso8601(st.minimum_time).substr(0, 16), st.minimum, sym_lo, lo,
        static_cast<double>(static_cast<TimeNs>(at) * kHour + start + kHour / 2 - st.minimum_time) / kHour,
        why);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string binary = std::string(MOURA_BINARY_DIR) + "/moura";
  std::filesystem::path data = std::filesystem::path(MOURA_SOURCE_DIR) / "../shared/data/activity";
  std::vector<int> years{2012, 2013, 2014, 2015, 2016};
  bool minutes_from_hours = true;
  std::vector<int> tuned{2012, 2013};
  moura::bench::DevSeriesOptions dev;
  bool storms = true;
  bool diagnosis = false;
  std::optional<double> expectile;
  const auto year_list = [](const std::string& v) {
    std::vector<int> out;
    std::istringstream s(v);
    std::string y;
    while (std::getline(s, y, ','))
      out.push_back(std::stoi(y));
    return out;
  };
  std::string storms_args;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-sc-noise") {
      dev.noise = false;
      continue;
    }
    if (a == "--diagnose") {
      diagnosis = true;
      continue;
    }
    if (a == "--no-storms") {
      storms = false;
      continue;
    }
    if (i + 1 >= argc) {
      fmt::print(stderr, "{}: a value is missing\n", a);
      return 2;
    }
    const std::string v = argv[++i];
    if (a == "--tuned") {
      tuned = year_list(v);
    } else if (a == "--sc-sym-scale") {
      dev.sym_scale = std::stod(v);
    } else if (a == "--moura") {
      binary = v;
    } else if (a == "--data") {
      data = v;
    } else if (a == "--input") {
      if (v != "hourly" && v != "minutes") {
        fmt::print(stderr, "--input: hourly or minutes\n");
        return 2;
      }
      minutes_from_hours = v == "minutes";
    } else if (a == "--baseline-expectile") {
      expectile = std::stod(v);
      storms_args += " --baseline-expectile " + v;
    } else if (a == "--storms-args") {
      storms_args += " " + v;
    } else if (a == "--years") {
      years = year_list(v);
    } else {
      fmt::print(stderr,
                 "usage: {} [--moura PATH] [--data DIR] [--input minutes|hourly] [--years 2012,...] "
                 "[--tuned 2012,2013] [--sc-sym-scale S] [--no-sc-noise] [--no-storms] [--diagnose] "
                 "[--storms-args \"ARGS\"]\n",
                 argv[0]);
      return 2;
    }
  }
  fmt::print("{} storms --json {}on ESK's {} against SYM-H and Ebro's SC list\n", binary,
             storms_args.empty() ? std::string() : storms_args + " ",
             minutes_from_hours ? "hourly means as minutes (linear between hour centres)"
                                : "hourly means as they are");
  const auto tmp =
      std::filesystem::temp_directory_path() / fmt::format("moura_activity_score_{}", ::getpid());
  std::filesystem::create_directories(tmp);
  struct Cleanup {
    std::filesystem::path p;
    ~Cleanup() {
      std::error_code ec;
      std::filesystem::remove_all(p, ec);
    }
  } cleanup{tmp};
  Score total;
  for (const int year : storms ? years : std::vector<int>{}) {
    const auto hor = data / fmt::format("esk{}dhor.hor", year);
    std::filesystem::path input = hor;
    if (minutes_from_hours) {
      input = tmp / fmt::format("esk{}dmin.min", year);
      if (!write_minutes_from_hours(hor, input)) return 1;
    }
    const auto json = run(shell_quoted(binary) + " storms --json " + storms_args + " --reference " +
                          shell_quoted(input.string()));
    const auto sym = read_sym_h(data / fmt::format("SYM-{}.dat.txt.bz2", year));
    if (!json || !sym) {
      fmt::print(stderr, "{}: could not read the storms or SYM-H\n", year);
      return 1;
    }
    std::vector<Flag> flags;
    std::vector<AllFlag> all_flags;
    const auto doc = nlohmann::json::parse(*json);
    for (const auto& e : doc.is_array() ? doc : doc["storms"]) {
      all_flags.push_back(
          {*moura::parse_iso8601(e["onset"].get<std::string>()),
           *moura::parse_iso8601(e["minimum_time"].get<std::string>()),
           e["end"].is_null() ? std::nullopt : moura::parse_iso8601(e["end"].get<std::string>()),
           e["class"].get<std::string>(), e["delta_h_scaled_nt"].get<double>()});
      Flag f{*moura::parse_iso8601(e["minimum_time"].get<std::string>()), e["class"].get<std::string>(), {}};
      if (!e["sudden_commencement"].is_null())
        f.sc = moura::parse_iso8601(e["sudden_commencement"]["time"].get<std::string>());
      flags.push_back(f);
    }
    Score s;
    for (const Storm& st : sym_h_storms(*sym)) {
      const bool intense = st.minimum <= -100;
      std::optional<TimeNs> best;
      for (const Flag& f : flags)
        if (moderate_or_worse(f) && std::llabs(f.minimum_time - st.minimum_time) <= 12 * kHour &&
            (!best || std::llabs(f.minimum_time - st.minimum_time) < *best))
          best = std::llabs(f.minimum_time - st.minimum_time);
      ++s.moderate;
      s.moderate_found += best.has_value();
      if (intense) {
        ++s.intense;
        s.intense_found += best.has_value();
        s.intense_minimum_3h += best && *best <= 3 * kHour;
      }
    }
    std::optional<TimeNs> previous;
    for (const Flag& f : flags) {
      if (!moderate_or_worse(f)) continue;
      s.flags_repeat += previous && f.minimum_time - *previous <= 12 * kHour;
      previous = f.minimum_time;
      ++s.flags;
      s.flags_true += lowest(*sym, f.minimum_time, 12 * kHour) <= -50;
    }
    for (const auto& [sc, type] : read_sc_list(data / fmt::format("ssc_{}_d.txt", year))) {
      ++s.sc;
      std::optional<TimeNs> best;
      for (const Flag& f : flags)
        if (f.sc && (!best || std::llabs(*f.sc - sc) < *best)) best = std::llabs(*f.sc - sc);
      if (best && *best <= 10 * kNsPerMinute) {
        ++s.sc_found_10min;
        s.sc_errors_s.push_back(static_cast<double>(*best) / kNsPerSecond);
      }
      s.sc_found_60min += best && *best <= 60 * kNsPerMinute;
    }
    print(std::to_string(year), s);
    if (diagnosis && minutes_from_hours) diagnose(year, input, *sym, all_flags, expectile);
    total.intense += s.intense;
    total.intense_found += s.intense_found;
    total.intense_minimum_3h += s.intense_minimum_3h;
    total.moderate += s.moderate;
    total.moderate_found += s.moderate_found;
    total.flags += s.flags;
    total.flags_true += s.flags_true;
    total.flags_repeat += s.flags_repeat;
    total.sc += s.sc;
    total.sc_found_10min += s.sc_found_10min;
    total.sc_found_60min += s.sc_found_60min;
    total.sc_errors_s.insert(total.sc_errors_s.end(), s.sc_errors_s.begin(), s.sc_errors_s.end());
  }
  if (storms) print("all", total);
  return score_commencements(binary, data, tmp, years, tuned, dev) ? 0 : 1;
}
