// `moura filter` and `moura storms`: the comparison stages of fusion/ driven in batch over
// IAGA-2002 files (DESIGN.md §2). The very objects the live service runs, fed from files.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/text.hpp"
#include "fusion/minute_filter.hpp"
#include "fusion/storm_detector.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/iaga2002.hpp"
#include "service/cli/command.hpp"
#include "service/cli/shared.hpp"

namespace moura::cli {

namespace {

// ---- moura filter ----------------------------------------------------------------------------

int run_filter(const std::vector<std::string>& in, const std::string& out) {
  std::vector<iaga::File> files;
  if (!read_iaga_files(in, files)) return kBadInput;
  iaga::Joined joined;
  if (auto e = iaga::join_in_time_order(files, joined)) {
    fmt::print(stderr, "{}\n", e->to_string());
    return kBadInput;
  }
  for (const std::string& n : joined.notes)
    fmt::print(stderr, "note: {}\n", n);
  if (!joined.first || joined.records.empty()) {
    fmt::print(stderr, "{}: no data records\n", in.front());
    return kBadInput;
  }
  const double interval = joined.first->interval_s();
  if (interval > 1.0 + 1e-9) {
    fmt::print(stderr, "{}: data interval is {} s; the filter takes one-second (or faster) data\n",
               joined.first->path, interval);
    return kBadInput;
  }
  const iaga::Header& in_header = joined.first->header;
  const auto channels = static_cast<std::size_t>(in_header.layout.columns);
  // An element never recorded (88888) stays so; any other absence becomes 99999.
  std::vector<bool> present(channels, false), not_recorded(channels, false);
  MinuteFilter filter(channels);
  std::vector<iaga::Record> minutes;
  const auto take = [&](const MinuteValue& m) {
    // Keep the series regular across gaps: minutes the filter skipped are written missing.
    while (!minutes.empty() && minutes.back().time + kNsPerMinute < m.time) {
      iaga::Record gap;
      gap.time = minutes.back().time + kNsPerMinute;
      gap.value.fill(std::nan(""));
      gap.gap.fill(iaga::Gap::missing);
      minutes.push_back(gap);
    }
    iaga::Record r;
    r.time = m.time;
    r.value.fill(std::nan(""));
    r.gap.fill(iaga::Gap::not_recorded);
    for (std::size_t c = 0; c < channels; ++c) {
      r.value[c] = m.value[c];
      r.gap[c] = std::isfinite(m.value[c]) ? iaga::Gap::present : iaga::Gap::missing;
    }
    minutes.push_back(r);
  };
  for (const iaga::Record& r : joined.records) {
    for (std::size_t c = 0; c < channels; ++c) {
      present[c] = present[c] || r.gap[c] == iaga::Gap::present;
      not_recorded[c] = not_recorded[c] || r.gap[c] == iaga::Gap::not_recorded ||
                        r.gap[c] == iaga::Gap::not_recorded_tenths;
    }
    filter.push(r.time, std::span<const double>(r.value.data(), channels));
    while (auto m = filter.pop())
      take(*m);
  }
  filter.finish();
  while (auto m = filter.pop())
    take(*m);
  for (iaga::Record& r : minutes)
    for (std::size_t c = 0; c < channels; ++c)
      if (!present[c] && not_recorded[c]) r.gap[c] = iaga::Gap::not_recorded;

  iaga::Header h = in_header;
  bool have_interval = false;
  for (iaga::HeaderLine& l : h.lines)
    if (l.kind == iaga::HeaderLine::Kind::field && iequals(l.label, "Data Interval Type")) {
      l.text = "Filtered 1-minute (00:15-01:45)";
      have_interval = true;
    }
  if (!have_interval)
    h.lines.push_back(
        {iaga::HeaderLine::Kind::field, "Data Interval Type", "Filtered 1-minute (00:15-01:45)"});
  h.lines.push_back({iaga::HeaderLine::Kind::comment, "",
                     "Minutes by moura filter: INTERMAGNET Gaussian, 91 taps, centred"});
  h.lines.push_back(
      {iaga::HeaderLine::Kind::comment, "", "on the minute; none where < 90 % of its weight is present."});
  if (filter.out_of_order() > 0)
    fmt::print(stderr, "note: {} samples out of time order were ignored\n", filter.out_of_order());
  return write_output(out, iaga::write_text(h, minutes));
}

// ---- moura storms ----------------------------------------------------------------------------

struct Stream {
  std::string source;
  std::vector<StormEvent> events;
  double latitude_deg = 0, scale = 1;
  std::size_t minutes = 0;
};

struct StormsOptions {
  std::vector<std::string> files;
  bool json = false;
  bool no_latitude_scaling = false;
  double latitude = std::nan("");
};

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
  std::vector<Stream> streams;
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
    StormDetector detector(so);
    Stream s;
    s.source = code;
    const auto collect = [&] {
      while (auto e = detector.pop())
        s.events.push_back(*e);
    };
    // Faster than one minute: through the minute filter first (the detector reads minutes).
    const bool seconds = joined.first->interval_s() > 0 && joined.first->interval_s() < 60;
    MinuteFilter filter(3);
    const auto feed_minute = [&](TimeNs t, double x, double y, double z) {
      detector.push(t, x, y, z);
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
    fmt::print("{}\n", list.dump(2));
    return kOk;
  }
  for (const Stream& s : streams) {
    fmt::print("{}: {} minutes, dipole latitude {:.1f}°, ΔH scaled by {:.3f}; {} storm{}\n", s.source,
               s.minutes, s.latitude_deg, s.scale, s.events.size(), s.events.size() == 1 ? "" : "s");
    for (const StormEvent& e : s.events)
      fmt::print("  {:<8} onset {}  minimum {} {:7.1f} nT  end {}{}\n", to_string(e.storm_class),
                 format_iso8601(e.onset), format_iso8601(e.minimum_time), e.delta_h_nt,
                 e.end ? format_iso8601(*e.end) : std::string("(open)"),
                 e.sudden_commencement
                     ? fmt::format("  SC {} {:+.1f} nT", format_iso8601(e.sudden_commencement->time),
                                   e.sudden_commencement->amplitude_nt)
                     : std::string());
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

void add_comparison_commands(CLI::App& app, int& exit_code) {
  auto in = std::make_shared<std::vector<std::string>>();
  auto out = std::make_shared<std::string>();
  CLI::App* filter = app.add_subcommand(
      "filter",
      "INTERMAGNET one-second to one-minute filter (91-tap Gaussian, 90 % rule), IAGA-2002 in and out");
  filter->add_option("--in", *in, "IAGA-2002 one-second files (joined in time order)")
      ->required()
      ->check(CLI::ExistingFile);
  filter->add_option("--out", *out, "IAGA-2002 minute file to write")->required();
  filter->callback([in, out, &exit_code] { exit_code = run_filter(*in, *out); });

  auto so = std::make_shared<StormsOptions>();
  CLI::App* storms = app.add_subcommand(
      "storms",
      "storm flags from H on observatory series (one stream per IAGA code; seconds are filtered to minutes)");
  storms->add_option("--reference", so->files, "IAGA-2002 files")->required()->check(CLI::ExistingFile);
  storms->add_flag("--json", so->json, "print the storms list as JSON (docs/comparison.md)");
  storms->add_flag("--no-latitude-scaling", so->no_latitude_scaling, "classify the station ΔH as it is");
  storms->add_option(
      "--latitude", so->latitude,
      "geomagnetic latitude (degrees) for the scaling; default: the dipole latitude from the data");
  storms->callback([so, &exit_code] { exit_code = run_storms(*so); });
}

}  // namespace moura::cli
