// `moura network-summary`: after a reprocessing (deploy/reprocess/README.md), every station of one or
// more stores side by side (docs/network-summary.md): the latest adopted ΔOFFSET of each axis with its 1σ
// (total, statistical, systematic), the latest rotation estimate of each sensor with its σ, the storms and
// the K index of each stream. One Markdown table on stdout, and the same as JSON (moura.network-summary/1).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "service/cli/command.hpp"
#include "service/cli/daemon/read_store.hpp"

namespace moura::cli {

namespace {

using nlohmann::json;

constexpr TimeNs kAllFrom = std::numeric_limits<TimeNs>::min() / 2;
constexpr TimeNs kAllTo = std::numeric_limits<TimeNs>::max() / 2;
constexpr int kPpmDecimals = 3, kDegDecimals = 5, kNtDecimals = 3;

struct NetworkSummaryOptions {
  std::vector<std::string> dbs;
  std::string json_out, markdown_out;
};

json jnum(double v, int decimals) {
  return json_rounded<json>(v, decimals);
}

json jtime(TimeNs t) {
  return t == 0 ? json(nullptr) : json(format_iso8601(t));
}

std::string minute_of(TimeNs t) {
  return format_iso8601(t).substr(0, 16) + "Z";
}

// "-3.600", or "n/a" where not assessed.
std::string fixed(double v, int decimals) {
  const double r = round_to(v, decimals);
  return std::isfinite(r) ? fmt::format("{:.{}f}", r, decimals) : std::string("n/a");
}

// The stream an axis ("X1") or a source ("sensor1", an observatory) belongs to.
std::string stream_of_axis(const std::string& axis) {
  return axis.size() >= 2 ? "sensor" + axis.substr(1) : axis;
}

struct StationSummary {
  std::string station, db;
  std::optional<std::pair<TimeNs, TimeNs>> span;
  std::map<std::string, EstimateRow> latest_estimate;    // by axis
  std::map<std::string, RotationRow> latest_rotation;    // by sensor
  std::map<std::string, std::vector<StormRow>> storms;   // by source
  std::map<std::string, std::vector<KIndexRow>> kindex;  // by source
  std::vector<std::string> streams;                      // sensors first, then the other sources
};

StationSummary read_station(Store& store, const std::string& db, const std::string& station) {
  StationSummary s;
  s.station = station;
  s.db = db;
  s.span = store.minute_span(station);
  for (EstimateRow& e : store.estimates(station, kAllFrom, kAllTo))
    s.latest_estimate[e.axis] = std::move(e);  // in time order: the last one stays
  for (RotationRow& r : store.rotations(station, kAllFrom, kAllTo))
    s.latest_rotation[r.sensor] = std::move(r);
  for (StormRow& r : store.storms(station, kAllFrom, kAllTo))
    s.storms[r.source].push_back(std::move(r));
  for (KIndexRow& r : store.kindex(station, kAllFrom, kAllTo))
    s.kindex[r.source].push_back(std::move(r));
  std::set<std::string> sensors, others;
  for (const auto& [axis, e] : s.latest_estimate)
    sensors.insert(stream_of_axis(axis));
  for (const auto& [sensor, r] : s.latest_rotation)
    sensors.insert(sensor);
  for (const auto& [source, rows] : s.storms)
    (source.rfind("sensor", 0) == 0 ? sensors : others).insert(source);
  for (const auto& [source, rows] : s.kindex)
    (source.rfind("sensor", 0) == 0 ? sensors : others).insert(source);
  s.streams.assign(sensors.begin(), sensors.end());
  s.streams.insert(s.streams.end(), others.begin(), others.end());
  return s;
}

// The adopted ΔOFFSET of an estimate: the joint fit's (or its fallback's) with its total σ where the row has
// one (schema 2); else the regression with its standard error, which is statistical only.
struct Adopted {
  double value = std::numeric_limits<double>::quiet_NaN(), total = value, statistical = value,
         systematic = value;
  std::string source;
  bool statistical_only = false;
};

Adopted adopted_of(const EstimateRow& e) {
  Adopted a;
  if (std::isfinite(e.new_per_c)) {
    a.value = e.new_per_c;
    a.total = e.sigma_per_c;
    a.statistical = e.sigma_statistical_per_c;
    a.systematic = e.sigma_systematic_per_c;
    a.source = e.source.empty() ? "?" : e.source;
  } else {
    a.value = e.per_c;
    a.statistical = e.stderr_per_c;
    a.source = "regression";
    a.statistical_only = true;
  }
  return a;
}

const std::vector<KIndexRow> kNoK;
const std::vector<StormRow> kNoStorms;

template <class M>
const typename M::mapped_type& find_or(const M& m, const std::string& key,
                                       const typename M::mapped_type& none) {
  const auto it = m.find(key);
  return it == m.end() ? none : it->second;
}

const KIndexRow* largest_final(const std::vector<KIndexRow>& rows) {
  const KIndexRow* best = nullptr;
  for (const KIndexRow& k : rows)
    if (!k.provisional && (!best || k.k > best->k)) best = &k;  // the first of the largest
  return best;
}

const StormRow* strongest(const std::vector<StormRow>& rows) {
  const StormRow* best = nullptr;
  for (const StormRow& s : rows)
    if (!best || s.delta_h_scaled_nt < best->delta_h_scaled_nt) best = &s;
  return best;
}

json station_json(const StationSummary& s) {
  json estimates = json::object();
  for (const auto& [axis, e] : s.latest_estimate) {
    const Adopted a = adopted_of(e);
    estimates[axis] = {{"time", format_iso8601(e.time)},
                       {"source", a.source},
                       {"adopted_ppm_per_c", jnum(a.value * 1e6, kPpmDecimals)},
                       {"sigma_ppm_per_c", jnum(a.total * 1e6, kPpmDecimals)},
                       {"sigma_statistical_ppm_per_c", jnum(a.statistical * 1e6, kPpmDecimals)},
                       {"sigma_systematic_ppm_per_c", jnum(a.systematic * 1e6, kPpmDecimals)},
                       {"statistical_only", a.statistical_only},
                       {"regression_ppm_per_c", jnum(e.per_c * 1e6, kPpmDecimals)},
                       {"stderr_ppm_per_c", jnum(e.stderr_per_c * 1e6, kPpmDecimals)},
                       {"n", e.n},
                       {"status", e.status},
                       {"verdict", e.verdict}};
  }
  json rotations = json::object();
  for (const auto& [sensor, r] : s.latest_rotation) {
    json angle = json::array(), sigma = json::array(), stat = json::array(), sys = json::array();
    for (int i = 0; i < 3; ++i) {
      angle.push_back(jnum(r.angle_deg[i], kDegDecimals));
      sigma.push_back(jnum(r.angle_sigma_deg[i], kDegDecimals));
      stat.push_back(jnum(r.angle_sigma_statistical_deg[i], kDegDecimals));
      sys.push_back(jnum(r.angle_sigma_systematic_deg[i], kDegDecimals));
    }
    rotations[sensor] = {{"time", format_iso8601(r.time)},
                         {"valid", r.valid},
                         {"reason", r.reason},
                         {"angle_deg", angle},
                         {"angle_sigma_deg", sigma},
                         {"angle_sigma_statistical_deg", stat},
                         {"angle_sigma_systematic_deg", sys},
                         {"sigma_total_deg", jnum(r.sigma_total_deg, kDegDecimals)},
                         {"adopted", r.adopted},
                         {"applied", r.applied},
                         {"n", r.n},
                         {"days", r.days}};
  }
  json streams = json::object();
  for (const std::string& stream : s.streams) {
    json storms = json::array();
    for (const StormRow& r : find_or(s.storms, stream, kNoStorms))
      storms.push_back(
          {{"onset", format_iso8601(r.onset)},
           {"minimum", jtime(r.minimum_time)},
           {"end", jtime(r.end)},
           {"class", r.storm_class},
           {"delta_h_nt", jnum(r.delta_h_nt, kNtDecimals)},
           {"delta_h_scaled_nt", jnum(r.delta_h_scaled_nt, kNtDecimals)},
           {"sudden_commencement", jtime(r.sudden_commencement)},
           {"sudden_commencement_nt",
            r.sudden_commencement == 0 ? json(nullptr) : jnum(r.sudden_commencement_nt, kNtDecimals)}});
    json finals = json::array();
    json provisional = nullptr;
    for (const KIndexRow& k : find_or(s.kindex, stream, kNoK)) {
      if (k.provisional)
        provisional = {{"start", format_iso8601(k.start)}, {"k", k.k}, {"minutes", k.minutes}};
      else
        finals.push_back({{"start", format_iso8601(k.start)}, {"k", k.k}});
    }
    const KIndexRow* top = largest_final(find_or(s.kindex, stream, kNoK));
    streams[stream] = {{"storms", storms},
                       {"kindex",
                        {{"finals", finals.size()},
                         {"max_k", top ? json(top->k) : json(nullptr)},
                         {"max_k_start", top ? json(format_iso8601(top->start)) : json(nullptr)},
                         {"max_g", top ? json(top->g) : json(nullptr)},
                         {"final", finals},
                         {"provisional", provisional}}}};
  }
  return {{"station", s.station},
          {"db", s.db},
          {"first_minute", s.span ? json(format_iso8601(s.span->first)) : json(nullptr)},
          {"last_minute", s.span ? json(format_iso8601(s.span->second)) : json(nullptr)},
          {"estimates", estimates},
          {"rotations", rotations},
          {"streams", streams}};
}

// Markdown cells: "|" cannot appear inside one.
std::string cell(std::string text) {
  std::replace(text.begin(), text.end(), '|', '/');
  std::replace(text.begin(), text.end(), '\n', ' ');
  return text;
}

std::string estimate_cell(const StationSummary& s, const std::string& stream, const char* axis_letter) {
  if (stream.rfind("sensor", 0) != 0) return "";
  const std::string axis = axis_letter + stream.substr(6);
  const auto it = s.latest_estimate.find(axis);
  if (it == s.latest_estimate.end()) return "none stored";
  const Adopted a = adopted_of(it->second);
  if (a.statistical_only)
    return fmt::format("{} ± {} (statistical only; regression)", fixed(a.value * 1e6, kPpmDecimals),
                       fixed(a.statistical * 1e6, kPpmDecimals));
  if (!std::isfinite(a.total))
    return fmt::format("{} ± not assessed ({})", fixed(a.value * 1e6, kPpmDecimals), a.source);
  return fmt::format("{} ± {} (stat {}, sys {}; {})", fixed(a.value * 1e6, kPpmDecimals),
                     fixed(a.total * 1e6, kPpmDecimals), fixed(a.statistical * 1e6, kPpmDecimals),
                     fixed(a.systematic * 1e6, kPpmDecimals), a.source);
}

std::string rotation_cell(const StationSummary& s, const std::string& stream) {
  if (stream.rfind("sensor", 0) != 0) return "";
  const auto it = s.latest_rotation.find(stream);
  if (it == s.latest_rotation.end()) return "none stored";
  const RotationRow& r = it->second;
  if (!r.valid) return fmt::format("not valid: {}", r.reason.empty() ? "no reason stored" : r.reason);
  std::string out;
  const char* names[3] = {"N", "E", "D"};
  for (int i = 0; i < 3; ++i)
    out += fmt::format("{}{} {} ± {}", i ? ", " : "", names[i], fixed(r.angle_deg[i], 4),
                       fixed(r.angle_sigma_deg[i], 4));
  out += fmt::format(" (total {}; {})", fixed(r.sigma_total_deg, 4),
                     r.applied ? "applied" : (r.adopted ? "adopted" : "not adopted"));
  return out;
}

std::string storms_cell(const StationSummary& s, const std::string& stream) {
  const std::vector<StormRow>& rows = find_or(s.storms, stream, kNoStorms);
  const StormRow* top = strongest(rows);
  if (!top) return "0";
  return fmt::format("{} (strongest {} at {}, ΔH {} nT)", rows.size(), top->storm_class,
                     minute_of(top->onset), fixed(top->delta_h_nt, 1));
}

std::string kindex_cell(const StationSummary& s, const std::string& stream) {
  const std::vector<KIndexRow>& rows = find_or(s.kindex, stream, kNoK);
  const KIndexRow* top = largest_final(rows);
  const auto finals =
      std::count_if(rows.begin(), rows.end(), [](const KIndexRow& k) { return !k.provisional; });
  if (!top) return finals == 0 && rows.empty() ? "none" : "no final";
  return fmt::format("max {} (G{}) at {}; {} final", top->k, top->g,
                     format_iso8601(top->start).substr(0, 13) + "Z", finals);
}

std::string markdown(const std::vector<StationSummary>& stations) {
  std::string out = "# Network summary\n\n";
  out += fmt::format(
      "{} station{}. ΔOFFSET in ppm/°C: the latest adopted value ± its total 1σ (statistical, "
      "systematic; its source). Rotation: the latest estimate's angles about N, E, D in degrees "
      "± 1σ. Storms and K: per stream, over everything stored.\n\n",
      stations.size(), stations.size() == 1 ? "" : "s");
  out += "| station | stream | ΔOFFSET X | ΔOFFSET Y | ΔOFFSET Z | rotation (°) | storms | K |\n";
  out += "|---|---|---|---|---|---|---|---|\n";
  for (const StationSummary& s : stations) {
    if (s.streams.empty()) {
      out += fmt::format("| {} | — | none stored | none stored | none stored | none stored | 0 | none |\n",
                         cell(s.station));
      continue;
    }
    for (const std::string& stream : s.streams)
      out += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} |\n", cell(s.station), cell(stream),
                         cell(estimate_cell(s, stream, "X")), cell(estimate_cell(s, stream, "Y")),
                         cell(estimate_cell(s, stream, "Z")), cell(rotation_cell(s, stream)),
                         cell(storms_cell(s, stream)), cell(kindex_cell(s, stream)));
  }
  out += "\n";
  for (const StationSummary& s : stations)
    out += fmt::format(
        "- {}: {} ({})\n", s.station, s.db,
        s.span ? fmt::format("minutes {} … {}", minute_of(s.span->first), minute_of(s.span->second))
               : std::string("no minutes stored"));
  return out;
}

bool write_text(const std::string& path, const std::string& text, const char* option) {
  if (path == "-") {
    std::fwrite(text.data(), 1, text.size(), stdout);
    return true;
  }
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  if (!f) {
    fmt::print(stderr, "{} {}: cannot write the file\n", option, path);
    return false;
  }
  return true;
}

int run_network_summary(const NetworkSummaryOptions& o) {
  std::vector<StationSummary> stations;
  std::map<std::string, std::string> seen;  // station → the store it came from
  for (const std::string& db : o.dbs) {
    ReadStore rs = open_read_store(db);
    if (!rs.store) return rs.exit_code;
    if (rs.subjects.stations.empty()) {
      fmt::print(stderr, "--db {}: the store holds no station: nothing to summarise\n", db);
      return kBadInput;
    }
    for (const std::string& station : rs.subjects.stations) {
      const auto [it, fresh] = seen.emplace(station, db);
      if (!fresh) {
        fmt::print(stderr, "--db {}: station '{}' is also in {}: give each station's store once\n", db,
                   station, it->second);
        return kBadInput;
      }
      stations.push_back(read_station(*rs.store, db, station));
    }
  }
  std::sort(stations.begin(), stations.end(),
            [](const StationSummary& a, const StationSummary& b) { return a.station < b.station; });
  json doc = {{"format", "moura.network-summary/1"}, {"stations", json::array()}};
  for (const StationSummary& s : stations)
    doc["stations"].push_back(station_json(s));
  const std::string md = markdown(stations);
  if (!o.json_out.empty() && !write_text(o.json_out, doc.dump(2) + "\n", "--json")) return kFailure;
  // The table goes to stdout unless --markdown names a file, or --json took stdout.
  if (o.markdown_out.empty() && o.json_out == "-") return kOk;
  if (!write_text(o.markdown_out.empty() ? "-" : o.markdown_out, md, "--markdown")) return kFailure;
  return kOk;
}

}  // namespace

void add_network_summary_command(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<NetworkSummaryOptions>();
  CLI::App* cmd = app.add_subcommand(
      "network-summary",
      "Every station of the stores side by side: adopted ΔOFFSET with σs, rotation, storms, K "
      "(docs/network-summary.md)");
  cmd->add_option("--db", opts->dbs, "A store (SQLite) to read; repeat for each station's store")->required();
  cmd->add_option("--json", opts->json_out, "Also write the summary as JSON to this file ('-': stdout)");
  cmd->add_option("--markdown", opts->markdown_out,
                  "Write the Markdown table to this file (default: stdout, unless --json -)");
  cmd->callback([opts, &exit_code] { exit_code = run_network_summary(*opts); });
}

}  // namespace moura::cli
