// `moura storms`: the storm detector of fusion/ (StormDetector) driven in batch over IAGA-2002
// files, one stream per observatory (docs/architecture.md §2). The very object the live service runs, fed
// from files.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "fusion/commencement.hpp"
#include "fusion/kindex.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/storm_detector.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"
#include "service/cli/command.hpp"
#include "service/cli/kindex_output.hpp"
#include "service/cli/shared.hpp"
#include "service/config.hpp"

namespace moura::cli {

namespace {

struct Stream {
  std::string source;
  std::vector<StormEvent> events;
  std::vector<Commencement> commencements;
  double latitude_deg = 0, scale = 1;
  std::size_t minutes = 0;
};

struct StormsOptions {
  std::vector<std::string> files;
  bool json = false;
  bool no_latitude_scaling = false;
  double latitude = std::nan("");
  // The detector's recovery_hold_h (docs/activity.md: measured, not the default).
  std::optional<double> recovery_hold_h;
  // The detector's baseline_expectile (docs/activity.md).
  std::optional<double> baseline_expectile;
  // The K index (docs/activity.md): --kindex, its K9 (--k9, else each file's own, else the
  // config's [activity] k9_nt).
  bool kindex = false;
  std::optional<double> k9;
  std::string config;
};

nlohmann::ordered_json commencement_json(const std::string& source, const Commencement& c) {
  return {{"source", source},
          {"time", format_iso8601(c.time)},
          {"amplitude_nt", rounded(c.amplitude_nt, 1)},
          {"rise_time_min", rounded(c.rise_time_min, 0)},
          {"max_rate_nt_per_min", rounded(c.max_rate_nt_per_min, 1)},
          {"type", std::string(to_string(c.type))},
          {"type_final", c.type_final}};
}

int run_storms(const StormsOptions& opt) {
  std::vector<iaga::File> files;
  if (!read_iaga_files(opt.files, files)) return kBadInput;
  // One stream per observatory: its files joined in time order.
  std::map<std::string, std::vector<iaga::File>> by_code;
  for (iaga::File& f : files) {
    std::string code = f.header.iaga_code();
    std::transform(code.begin(), code.end(), code.begin(), [](unsigned char c) { return std::toupper(c); });
    by_code[code].push_back(std::move(f));
  }
  std::optional<double> config_k9, config_longitude;
  if (!opt.config.empty()) {
    Config c;
    if (auto r = load_config(opt.config, c); !r) {
      fmt::print(stderr, "{}\n", r.error->to_string());
      return kBadInput;
    }
    config_k9 = c.station.activity.k9_nt;
    config_longitude = c.station.activity.longitude_deg;
  }
  std::vector<Stream> streams;
  std::vector<KStream> kstreams;
  for (auto& [code, group] : by_code) {
    iaga::Joined joined;
    if (auto e = iaga::join_in_time_order(group, joined)) {
      fmt::print(stderr, "{}\n", e->to_string());
      return kBadInput;
    }
    for (const std::string& n : joined.notes)
      fmt::print(stderr, "note: {}\n", n);
    if (!joined.first) continue;
    iaga::XyzConverter conv;
    if (auto e = iaga::XyzConverter::make(joined.first->header, joined.first->data_type(), joined.first->path,
                                          conv)) {
      fmt::print(stderr, "{}\n", e->to_string());
      return kBadInput;
    }
    StormDetectorOptions so;
    so.source = code;
    so.latitude_scaling = !opt.no_latitude_scaling;
    if (std::isfinite(opt.latitude)) so.geomagnetic_latitude_deg = opt.latitude;
    if (opt.recovery_hold_h) so.recovery_hold_h = *opt.recovery_hold_h;
    if (opt.baseline_expectile) so.baseline_expectile = *opt.baseline_expectile;
    StormDetector detector(so);
    // Sudden commencements beside the storm flags (fusion/commencement.hpp): H, and the detector's
    // Dst-equivalent ΔH as the storm index that tells an SSC from an SI.
    CommencementDetector commencement;
    std::optional<KIndex> kindex;
    KStream ks;
    if (opt.kindex) {
      const auto k9 = choose_k9(opt.k9, joined.first->header, config_k9);
      const auto lon = joined.first->header.number_field("Geodetic Longitude");
      if (!k9 || (!lon && !config_longitude)) {
        fmt::print(
            stderr, "{}: {}: {}\n", joined.first->path, code,
            !k9 ? "no K9 lower limit for the K index: give --k9 NT, or [activity] k9_nt with --config"
                : "no longitude for the K index's local time (no Geodetic Longitude in the header): give "
                  "[activity] longitude_deg with --config");
        return kBadInput;
      }
      ks.source = code;
      ks.k9 = *k9;
      ks.longitude_deg = lon ? *lon : *config_longitude;
      kindex.emplace(KIndexOptions{.k9_nt = ks.k9.k9_nt, .longitude_deg = ks.longitude_deg});
    }
    Stream s;
    s.source = code;
    const auto collect = [&] {
      while (auto e = detector.pop())
        s.events.push_back(*e);
      while (auto c = commencement.pop())
        s.commencements.push_back(*c);
    };
    // Faster than one minute: through the minute filter first (the detector reads minutes).
    const bool seconds = joined.first->interval_s() > 0 && joined.first->interval_s() < 60;
    MinuteFilter filter(3);
    const auto feed_minute = [&](TimeNs t, double x, double y, double z) {
      detector.push(t, x, y, z);
      commencement.push(
          t, std::hypot(x, y),
          detector.warmed_up() ? detector.last_delta_h_nt() * detector.latitude_scale() : std::nan(""));
      if (kindex) kindex->push(t, x, y);
      ++s.minutes;
      collect();
    };
    for (const iaga::Record& r : joined.records) {
      const iaga::XyzSample x = conv.convert(r);
      if (!seconds) {
        feed_minute(x.time, x.x, x.y, x.z);
        continue;
      }
      const std::array<double, 3> v{x.x, x.y, x.z};
      filter.push(x.time, v);
      while (auto m = filter.pop())
        feed_minute(m->time, m->value[0], m->value[1], m->value[2]);
    }
    if (seconds) {
      filter.finish();
      while (auto m = filter.pop())
        feed_minute(m->time, m->value[0], m->value[1], m->value[2]);
    }
    if (detector.open_event()) s.events.push_back(*detector.open_event());
    commencement.finish();
    collect();
    // Each storm's sudden_commencement by the rule of fusion/commencement.hpp (storm_commencement).
    for (StormEvent& e : s.events)
      attach_commencement(e, s.commencements);
    if (kindex) {
      kindex->finish();
      while (auto i = kindex->pop())
        ks.intervals.push_back(*i);
      kstreams.push_back(std::move(ks));
    }
    if (!detector.warmed_up())
      fmt::print(stderr, "note: {}: {} minutes, less than the hour the baseline needs; no flags\n", code,
                 s.minutes);
    s.latitude_deg = detector.latitude_deg();
    s.scale = detector.latitude_scale();
    streams.push_back(std::move(s));
  }
  if (opt.json) {
    nlohmann::ordered_json list = nlohmann::ordered_json::array();
    for (const Stream& s : streams)
      for (const StormEvent& e : s.events)
        list.push_back(storm_json(e, s.scale));
    nlohmann::ordered_json commencements = nlohmann::ordered_json::array();
    for (const Stream& s : streams)
      for (const Commencement& c : s.commencements)
        commencements.push_back(commencement_json(s.source, c));
    // One document: the storms list, the commencements and, with --kindex, the K index.
    nlohmann::ordered_json doc;
    doc["storms"] = std::move(list);
    doc["commencements"] = std::move(commencements);
    if (opt.kindex) {
      doc["kindex"] = kindex_json(kstreams);
      doc["kindex_days"] = kindex_days_json(kstreams);
    }
    fmt::print("{}\n", json_text(doc, 2));
    return kOk;
  }
  for (const Stream& s : streams) {
    fmt::print("{}: {} minutes, dipole latitude {:.1f}°, ΔH scaled by {:.3f}; {} storm{}\n", s.source,
               s.minutes, s.latitude_deg, s.scale, s.events.size(), s.events.size() == 1 ? "" : "s");
    for (const StormEvent& e : s.events)
      fmt::print("  {:<8} onset {}  minimum {} {:7.1f} nT (Dst-equivalent {:.1f})  end {}{}\n",
                 to_string(e.storm_class), format_iso8601(e.onset), format_iso8601(e.minimum_time),
                 e.delta_h_nt, e.delta_h_scaled_nt, e.end ? format_iso8601(*e.end) : std::string("(open)"),
                 e.sudden_commencement
                     ? fmt::format("  SC {} {:+.1f} nT", format_iso8601(e.sudden_commencement->time),
                                   e.sudden_commencement->amplitude_nt)
                     : std::string());
    fmt::print("  {} sudden commencement{}\n", s.commencements.size(),
               s.commencements.size() == 1 ? "" : "s");
    for (const Commencement& c : s.commencements)
      fmt::print("  {:<3} {}  {:+6.1f} nT  rise {:2.0f} min  {:4.1f} nT/min{}\n", to_string(c.type),
                 format_iso8601(c.time), c.amplitude_nt, c.rise_time_min, c.max_rate_nt_per_min,
                 c.type_final ? "" : "  (type: less than 48 h of data after it)");
    for (const KStream& k : kstreams)
      if (k.source == s.source) fmt::print("{}", kindex_table(k));
  }
  for (std::size_t i = 0; i < streams.size(); ++i)
    for (std::size_t j = i + 1; j < streams.size(); ++j) {
      const StormAgreement g = agree(streams[i].events, streams[j].events);
      fmt::print("agreement {} / {}: {} matched, {} only in {}, {} only in {}; score {:.2f}\n",
                 streams[i].source, streams[j].source, g.matched.size(), g.only_a.size(), streams[i].source,
                 g.only_b.size(), streams[j].source, g.score);
    }
  return kOk;
}

}  // namespace

void add_storms_command(CLI::App& app, int& exit_code) {
  auto so = std::make_shared<StormsOptions>();
  CLI::App* storms = app.add_subcommand(
      "storms",
      "storm flags from H on observatory series (one stream per IAGA code; seconds are filtered to minutes)");
  storms->add_option("--reference", so->files, "IAGA-2002 files")->required()->check(CLI::ExistingFile);
  storms->add_flag("--json", so->json,
                   "print JSON: {storms, commencements[, kindex, kindex_days]} (docs/comparison.md, "
                   "docs/activity.md)");
  storms->add_flag("--no-latitude-scaling", so->no_latitude_scaling, "classify the station ΔH as it is");
  storms->add_option(
      "--latitude", so->latitude,
      "geomagnetic latitude (degrees) for the scaling; default: the dipole latitude from the data");
  storms
      ->add_option("--recovery-hold", so->recovery_hold_h,
                   "hours the hourly mean must stay above half the weak threshold to end a storm "
                   "(default 6; docs/activity.md)")
      ->check(CLI::Range(0.25, 48.0));
  storms
      ->add_option("--baseline-expectile", so->baseline_expectile,
                   "the quiet baseline's expectile of the quiet samples (0.5: their mean; docs/activity.md)")
      ->check(CLI::Range(0.05, 0.95));
  storms->add_flag("--kindex", so->kindex,
                   "also the K index per 3-hour UT interval (FMI method), the daily sum, Ak and NOAA G "
                   "(docs/activity.md)");
  storms
      ->add_option("--k9", so->k9,
                   "the K9 lower limit (nT) for --kindex; default: the file's K9-limit comment, "
                   "else [activity] k9_nt of --config")
      ->check(CLI::Range(50.0, 5000.0));
  storms->add_option("--config", so->config, "a station config: its [activity] k9_nt and longitude_deg")
      ->check(CLI::ExistingFile);
  storms->callback([so, &exit_code] { exit_code = run_storms(*so); });
}

}  // namespace moura::cli
