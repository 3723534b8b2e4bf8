#include "service/hapi_server.hpp"

#include <httplib.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <set>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "service/store.hpp"
#include "service/version.hpp"

namespace moura {

namespace {

constexpr const char* kHapiVersion = "3.1";
constexpr TimeNs kMinuteNs = 60 * kNsPerSecond;
constexpr int kTimeLength = 20;  // yyyy-mm-ddThh:mm:ssZ
constexpr const char* kTimeFill = "9999-12-31T23:59:59Z";

// ---------------------------------------------------------------- times

bool digits(std::string_view s, std::size_t at, std::size_t n, int& out) {
  if (at + n > s.size()) return false;
  int v = 0;
  for (std::size_t i = at; i < at + n; ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    v = v * 10 + (s[i] - '0');
  }
  out = v;
  return true;
}

void append_time(std::string& out, TimeNs t) {
  const std::int64_t day = floor_div(t, kNsPerDay);
  const std::int64_t s = floor_div(t - day * kNsPerDay, kNsPerSecond);
  const CivilDate c = civil_from_days(day);
  fmt::format_to(std::back_inserter(out), "{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}Z", c.year, c.month,
                 c.day, s / 3600, s / 60 % 60, s % 60);
}

std::string time_text(TimeNs t) {
  std::string s;
  append_time(s, t);
  return s;
}

// ---------------------------------------------------------------- datasets

enum class Kind { minutes, comparison, offset, storms, kindex };
enum class Style { fixed, scientific, integer, text, time };

struct Param {
  std::string name, type, units;
  int size = 0;  // 0: a scalar
  Style style = Style::fixed;
  int length = 0;  // strings and times
  std::string description;
};

struct Dataset {
  std::string id, title, description;
  Kind kind = Kind::minutes;
  int sensor = 1;
  std::string axis;
  std::string cadence;
  std::vector<Param> params;
};

Param time_param() {
  return {"Time",
          "isotime",
          "UTC",
          0,
          Style::time,
          kTimeLength,
          "the minute (the estimate's, the storm's onset)"};
}
Param nt(std::string name, int size, std::string description) {
  return {std::move(name), "double", "nT", size, Style::fixed, 0, std::move(description)};
}

std::vector<Dataset> make_datasets(const HapiServerOptions& o) {
  std::string code = o.export_.iaga_code;
  for (char& c : code)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  std::vector<Dataset> out;
  const auto minutes = [&](const std::string& id, int sensor, const std::string& title) {
    Dataset d;
    d.id = id;
    d.title = title;
    d.description = fmt::format(
        "One-minute values of station {} sensor {} (INTERMAGNET 91-tap Gaussian of the calibrated frames), "
        "north east down, nT (docs/hapi.md)",
        o.station, sensor);
    d.kind = Kind::minutes;
    d.sensor = sensor;
    d.cadence = "PT1M";
    d.params = {
        time_param(),
        nt("Field_Vector", 3, "X Y Z (north, east, down)"),
        nt("Field_Magnitude", 0, "|B| of X Y Z (not an independent scalar)"),
        {"Temperature", "double", "degC", 0, Style::fixed, 0, "the sensor's temperature (TMP1 or TMP2)"},
        {"Filter_Coverage", "double", "", 0, Style::fixed, 0,
         "fraction of the filter window's weight present"}};
    out.push_back(d);
  };
  minutes(code + "/sensor1/PT1M/xyzf", 1, "Sensor 1, one-minute X Y Z");
  minutes(code + "/sensor2/PT1M/xyzf", 2, "Sensor 2, one-minute X Y Z");
  // INTERMAGNET's own dataset names for the exported sensor, so that a client written for INTERMAGNET
  // (moura fetch --api hapi among them) reads the station as it reads an observatory.
  const bool provisional = o.export_.data_type == ExportDataType::provisional;
  for (const char* state : {provisional ? "adjusted" : "reported", "adj-or-rep", "best-avail"})
    minutes(fmt::format("{}/{}/PT1M/xyzf", code, state), o.export_.sensor,
            fmt::format("Sensor {} ([export] sensor) under INTERMAGNET's name, {}", o.export_.sensor,
                        provisional ? "provisional" : "variation"));
  {
    Dataset d;
    d.id = code + "/comparison/PT1M";
    d.title = fmt::format("Comparison with the reference {}", o.observatory);
    d.description = "The reference's X Y Z, both sensors' and the axis residuals (docs/comparison.md)";
    d.kind = Kind::comparison;
    d.cadence = "PT1M";
    d.params = {time_param(),
                nt("Reference", 3, "the reference's X Y Z"),
                nt("Sensor1", 3, "sensor 1's X Y Z"),
                nt("Sensor2", 3, "sensor 2's X Y Z"),
                nt("Residual", 6, "X1 Y1 Z1 X2 Y2 Z2: the calibrated projection minus the reference's"),
                {"Temperature1", "double", "degC", 0, Style::fixed, 0, "TMP1"},
                {"Temperature2", "double", "degC", 0, Style::fixed, 0, "TMP2"}};
    out.push_back(d);
  }
  for (const char* axis : {"X1", "Y1", "Z1", "X2", "Y2", "Z2"}) {
    Dataset d;
    d.id = fmt::format("{}/delta_offset/{}", code, axis);
    d.title = fmt::format("dOFFSET estimates of axis {} with their sigmas", axis);
    d.description =
        "The adopted thermal offset drift and its 1-sigma (total, statistical, systematic), the "
        "regression and Eq. 22 beside it (docs/joint_fit.md)";
    d.kind = Kind::offset;
    d.axis = axis;
    d.params = {time_param(),
                {"Delta_Offset", "double", "1/degC", 0, Style::scientific, 0, "the adopted dOFFSET"},
                {"Sigma", "double", "1/degC", 0, Style::scientific, 0, "total 1-sigma"},
                {"Sigma_Statistical", "double", "1/degC", 0, Style::scientific, 0, "statistical 1-sigma"},
                {"Sigma_Systematic", "double", "1/degC", 0, Style::scientific, 0, "systematic 1-sigma"},
                {"Source", "string", "", 0, Style::text, 12, "joint_fit, regression, eq22 or applied"},
                {"Regression", "double", "1/degC", 0, Style::scientific, 0, "the regression's dOFFSET"},
                {"Regression_Stderr", "double", "1/degC", 0, Style::scientific, 0, "its standard error"},
                {"Eq22", "double", "ppm/degC", 0, Style::fixed, 0, "Eq. 22"},
                {"Samples", "integer", "", 0, Style::integer, 0, "n"},
                {"Status", "string", "", 0, Style::text, 32, "the estimator's status"}};
    out.push_back(d);
  }
  {
    Dataset d;
    d.id = code + "/storms";
    d.title = "Storm events";
    d.description = "Storm events of each stream (source), by onset (docs/comparison.md, Storm flags)";
    d.kind = Kind::storms;
    d.params = {time_param(),
                {"Source", "string", "", 0, Style::text, 16, "the stream"},
                {"Minimum_Time", "isotime", "UTC", 0, Style::time, kTimeLength, "the minimum of H"},
                {"End", "isotime", "UTC", 0, Style::time, kTimeLength, "the end (fill while it goes on)"},
                nt("Delta_H", 0, "the observed dH"),
                nt("Delta_H_Scaled", 0, "the Dst-equivalent dH the class is decided from"),
                {"Class", "string", "", 0, Style::text, 16, "the class"},
                {"Sudden_Commencement", "isotime", "UTC", 0, Style::time, kTimeLength, "fill without one"},
                nt("Sudden_Commencement_nT", 0, "its size")};
    out.push_back(d);
  }
  // The K index, one dataset per stream (HAPI: one record per time): sensor 1, sensor 2, the reference.
  for (const auto& [name, source] : std::vector<std::pair<std::string, std::string>>{
           {"sensor1", "sensor1"}, {"sensor2", "sensor2"}, {"reference", o.observatory}}) {
    Dataset d;
    d.id = fmt::format("{}/kindex/{}", code, name);
    d.title = fmt::format("K index of {}", name == "reference" ? "the reference " + o.observatory : name);
    d.description =
        "The K index (FMI method) per 3-hour UT interval, by interval start; the running interval's "
        "provisional value until its final replaces it (docs/activity.md)";
    d.kind = Kind::kindex;
    d.axis = source;
    d.cadence = "PT3H";
    d.params = {time_param(),
                {"K", "integer", "", 0, Style::integer, 0, "0 ... 9"},
                nt("Range", 0, "the larger of the X and Y ranges after Sq is removed"),
                nt("Range_X", 0, "X's range after Sq is removed"),
                nt("Range_Y", 0, "Y's range after Sq is removed"),
                {"Minutes", "integer", "", 0, Style::integer, 0, "minutes of data in the interval"},
                {"Provisional", "integer", "", 0, Style::integer, 0, "1: the running interval's, not final"},
                nt("K9", 0, "the K9 lower limit the class was found with"),
                {"Ak", "integer", "", 0, Style::integer, 0, "equivalent amplitude of K (the ap table)"},
                {"G", "integer", "", 0, Style::integer, 0, "NOAA geomagnetic storm scale of K (0 below K5)"}};
    out.push_back(d);
  }
  return out;
}

nlohmann::json param_json(const Param& p) {
  nlohmann::json j{{"name", p.name}, {"type", p.type}};
  j["units"] = p.units.empty() ? nlohmann::json(nullptr) : nlohmann::json(p.units);
  if (p.name == "Time")
    j["fill"] = nullptr;
  else if (p.style == Style::time)
    j["fill"] = kTimeFill;
  else if (p.style == Style::text)
    j["fill"] = "";
  else if (p.style == Style::integer)
    j["fill"] = "-1";
  else
    j["fill"] = "99999.0";
  if (p.length > 0) j["length"] = p.length;
  if (p.size > 0) j["size"] = nlohmann::json::array({p.size});
  if (!p.description.empty()) j["description"] = p.description;
  return j;
}

// ---------------------------------------------------------------- status

struct Status {
  int code = 1200;
  std::string message = "OK";
};

int http_status(int hapi) {
  if (hapi == 1406 || hapi == 1407) return 404;
  if (hapi >= 1500) return 500;
  if (hapi >= 1400) return 400;
  return 200;
}

nlohmann::json status_json(const Status& s) {
  return {{"HAPI", kHapiVersion}, {"status", {{"code", s.code}, {"message", s.message}}}};
}

void send_json(httplib::Response& res, const Status& s, nlohmann::json body) {
  body["HAPI"] = kHapiVersion;
  body["status"] = {{"code", s.code}, {"message", s.message}};
  res.status = http_status(s.code);
  res.set_content(json_text(body, 1) + "\n", "application/json");
}

void send_error(httplib::Response& res, int code, const std::string& message) {
  res.status = http_status(code);
  res.set_content(json_text(status_json({code, message})) + "\n", "application/json");
}

// ---------------------------------------------------------------- rows

// Writes one record in CSV or JSON, each parameter only when selected.
class RowWriter {
 public:
  // `first_row` outlives the writer: a stream's chunks each have their own writer.
  RowWriter(std::string& out, bool json, const std::vector<bool>& selected, bool& first_row)
      : out_(out), json_(json), selected_(selected), first_row_(first_row) {}

  void begin(TimeNs t) {
    if (json_) out_ += first_row_ ? "[\"" : ",\n[\"";
    first_row_ = false;
    append_time(out_, t);
    if (json_) out_ += '"';
    p_ = 1;
  }
  void numbers(const double* v, int n, Style /*style: the units' kind, one text for all*/) {
    if (!take()) return;
    if (json_ && n > 1) out_ += ",[";
    for (int i = 0; i < n; ++i) {
      if (!json_ || n == 1 || i > 0) out_ += ',';
      // The shortest text that reads back as the stored double: a client gets the store's value exactly.
      if (!std::isfinite(v[i]))
        out_ += "99999.0";
      else
        fmt::format_to(std::back_inserter(out_), "{}", v[i]);
    }
    if (json_ && n > 1) out_ += ']';
  }
  void number(double v, Style style = Style::fixed) { numbers(&v, 1, style); }
  void integer(std::int64_t v) {
    if (!take()) return;
    fmt::format_to(std::back_inserter(out_), ",{}", v);
  }
  void text(std::string_view s, std::size_t length) {
    if (!take()) return;
    std::string v(s.substr(0, length));
    const bool quote = json_ || v.find_first_of(",\"\n") != std::string::npos;
    out_ += ',';
    if (!quote) {
      out_ += v;
      return;
    }
    if (json_) {
      out_ += json_text(nlohmann::json(v));
      return;
    }
    out_ += '"';
    for (char c : v)
      out_ += c == '"' ? std::string("\"\"") : std::string(1, c);
    out_ += '"';
  }
  void time(TimeNs t, bool present) {
    if (!take()) return;
    out_ += json_ ? ",\"" : ",";
    if (present)
      append_time(out_, t);
    else
      out_ += kTimeFill;
    if (json_) out_ += '"';
  }
  void end() { out_ += json_ ? "]" : "\n"; }

 private:
  bool take() { return selected_[p_++]; }
  std::string& out_;
  bool json_;
  const std::vector<bool>& selected_;
  std::size_t p_ = 1;
  bool& first_row_;
};

void write_minute(RowWriter& w, const MinuteRow& r, int sensor) {
  const std::array<double, 3>& b = sensor == 2 ? r.b2 : r.b1;
  w.begin(r.time);
  w.numbers(b.data(), 3, Style::fixed);
  const bool whole = std::isfinite(b[0]) && std::isfinite(b[1]) && std::isfinite(b[2]);
  w.number(whole ? std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) : NAN);
  w.number(sensor == 2 ? r.tmp2 : r.tmp1);
  w.number(r.coverage);
  w.end();
}

void write_comparison(RowWriter& w, const ComparisonRow& r) {
  w.begin(r.time);
  w.numbers(r.reference.data(), 3, Style::fixed);
  w.numbers(r.sensor1.data(), 3, Style::fixed);
  w.numbers(r.sensor2.data(), 3, Style::fixed);
  w.numbers(r.residual.data(), 6, Style::fixed);
  w.number(r.temperature1);
  w.number(r.temperature2);
  w.end();
}

void write_estimate(RowWriter& w, const EstimateRow& e) {
  w.begin(e.time);
  w.number(e.new_per_c, Style::scientific);
  w.number(e.sigma_per_c, Style::scientific);
  w.number(e.sigma_statistical_per_c, Style::scientific);
  w.number(e.sigma_systematic_per_c, Style::scientific);
  w.text(e.source, 12);
  w.number(e.per_c, Style::scientific);
  w.number(e.stderr_per_c, Style::scientific);
  w.number(e.eq22_ppm_per_c);
  w.integer(e.n);
  w.text(e.status, 32);
  w.end();
}

void write_storm(RowWriter& w, const StormRow& s) {
  w.begin(s.onset);
  w.text(s.source, 16);
  w.time(s.minimum_time, s.minimum_time != 0);
  w.time(s.end, s.end != 0);
  w.number(s.delta_h_nt);
  w.number(s.delta_h_scaled_nt);
  w.text(s.storm_class, 16);
  w.time(s.sudden_commencement, s.sudden_commencement != 0);
  w.number(s.sudden_commencement != 0 ? s.sudden_commencement_nt : NAN);
  w.end();
}

void write_kindex(RowWriter& w, const KIndexRow& k) {
  w.begin(k.start);
  w.integer(k.k);
  w.number(k.range_nt);
  w.number(k.range_x_nt);
  w.number(k.range_y_nt);
  w.integer(k.minutes);
  w.integer(k.provisional ? 1 : 0);
  w.number(k.k9_nt);
  w.integer(k.ak);
  w.integer(k.g);
  w.end();
}

// What one data response streams: the store it reads, where it stands, what is left.
struct Stream {
  std::unique_ptr<Store> store;
  std::string station;
  const Dataset* dataset = nullptr;
  std::vector<bool> selected;
  bool json = false;
  TimeNs cursor = 0, stop = 0;
  std::int64_t rows_left = 0;  // the cap: never more than counted
  std::string head, tail;      // JSON: the header before the rows and "]}" after
  std::vector<EstimateRow> estimates;
  std::vector<StormRow> storms;
  std::vector<KIndexRow> kindex;
  bool started = false;
  bool first_row = true;
};

}  // namespace

// ---------------------------------------------------------------- parse_hapi_time

std::optional<TimeNs> parse_hapi_time(std::string_view s) {
  if (!s.empty() && s.back() == 'Z') s.remove_suffix(1);
  int year = 0, month = 1, dom = 1, doy = 0, h = 0, mi = 0, se = 0;
  if (!digits(s, 0, 4, year)) return std::nullopt;
  std::size_t p = 4;
  bool by_doy = false;
  if (p < s.size() && s[p] == '-') {
    // yyyy-ddd or yyyy-mm[-dd]
    std::size_t q = p + 1;
    while (q < s.size() && s[q] >= '0' && s[q] <= '9')
      ++q;
    if (q - p - 1 == 3) {
      if (!digits(s, p + 1, 3, doy)) return std::nullopt;
      by_doy = true;
      p = q;
    } else if (q - p - 1 == 2) {
      if (!digits(s, p + 1, 2, month)) return std::nullopt;
      p = q;
      if (p < s.size() && s[p] == '-') {
        if (!digits(s, p + 1, 2, dom)) return std::nullopt;
        p += 3;
      }
    } else {
      return std::nullopt;
    }
  }
  TimeNs frac = 0;
  if (p < s.size()) {
    if (s[p] != 'T' || !digits(s, p + 1, 2, h)) return std::nullopt;
    p += 3;
    if (p < s.size()) {
      if (s[p] != ':' || !digits(s, p + 1, 2, mi)) return std::nullopt;
      p += 3;
    }
    if (p < s.size()) {
      if (s[p] != ':' || !digits(s, p + 1, 2, se)) return std::nullopt;
      p += 3;
    }
    if (p < s.size()) {
      if (s[p] != '.' || p + 1 >= s.size()) return std::nullopt;
      int n = 0;
      for (++p; p < s.size(); ++p) {
        if (s[p] < '0' || s[p] > '9') return std::nullopt;
        if (n < 9) {
          frac = frac * 10 + (s[p] - '0');
          ++n;
        }
      }
      for (; n < 9; ++n)
        frac *= 10;
    }
  }
  if (h > 24 || mi > 59 || se > 60 || (h == 24 && (mi != 0 || se != 0 || frac != 0))) return std::nullopt;
  if (se == 60) return std::nullopt;  // a leap second: the store's time has none
  std::optional<std::int64_t> days;
  if (by_doy) {
    const auto jan1 = days_from_civil({year, 1, 1});
    const auto next = days_from_civil({year + 1, 1, 1});
    if (!jan1 || !next || doy < 1 || doy > *next - *jan1) return std::nullopt;
    days = *jan1 + doy - 1;
  } else {
    days = days_from_civil({year, static_cast<unsigned>(month), static_cast<unsigned>(dom)});
  }
  if (!days || !representable_day(*days) || !representable_day(*days + 1)) return std::nullopt;
  return *days * kNsPerDay + (static_cast<TimeNs>(h) * 3600 + mi * 60 + se) * kNsPerSecond + frac;
}

// ---------------------------------------------------------------- the server

struct HapiServer::Impl {
  HapiServerOptions options;
  std::vector<Dataset> datasets;
  std::string token;
  std::unique_ptr<httplib::Server> server;
  std::thread thread;
  int port = 0;
  bool tls = false;
  std::atomic<std::uint64_t> requests{0};

  const Dataset* find(const std::string& id) const {
    for (const Dataset& d : datasets)
      if (d.id == id) return &d;
    return nullptr;
  }

  std::unique_ptr<Store> open_store(std::string& error) const {
    return Store::open(options.store_path, error, /*read_only=*/true);
  }

  // The dataset's valid range: the station's first minute to its last minute's end.
  std::pair<TimeNs, TimeNs> span(Store& store) const {
    const auto s = store.minute_span(options.station);
    if (!s) return {0, 0};
    return {s->first, s->second + kMinuteNs};
  }

  nlohmann::json info_json(const Dataset& d, const std::vector<bool>& selected,
                           std::pair<TimeNs, TimeNs> range) const {
    nlohmann::json params = nlohmann::json::array();
    for (std::size_t i = 0; i < d.params.size(); ++i)
      if (selected[i]) params.push_back(param_json(d.params[i]));
    nlohmann::json j{{"HAPI", kHapiVersion},
                     {"status", {{"code", 1200}, {"message", "OK"}}},
                     {"startDate", time_text(range.first)},
                     {"stopDate", time_text(range.second)},
                     {"parameters", params},
                     {"description", d.description}};
    if (!d.cadence.empty()) j["cadence"] = d.cadence;
    j["timeStampLocation"] = "center";
    return j;
  }

  // `parameters=` against the dataset: the selection (Time always), or a status.
  std::optional<Status> select(const Dataset& d, const httplib::Request& req,
                               std::vector<bool>& selected) const {
    selected.assign(d.params.size(), true);
    if (!req.has_param("parameters")) return std::nullopt;
    const std::string list = req.get_param_value("parameters");
    if (list.empty()) return Status{1400, "Bad request - user input error: parameters= names none"};
    std::fill(selected.begin(), selected.end(), false);
    selected[0] = true;
    std::size_t last = 0;
    bool any = false;
    for (std::size_t b = 0;;) {
      const std::size_t comma = list.find(',', b);
      const std::string name = list.substr(b, comma == std::string::npos ? std::string::npos : comma - b);
      std::size_t k = 0;
      while (k < d.params.size() && d.params[k].name != name)
        ++k;
      if (k == d.params.size()) return Status{1407, "Bad request - unknown dataset parameter"};
      if (any && k <= last) return Status{1411, "Bad request - out-of-order or duplicate parameters"};
      any = true;
      last = k;
      selected[k] = true;
      if (comma == std::string::npos) break;
      b = comma + 1;
    }
    return std::nullopt;
  }

  static std::optional<Status> unknown_parameters(const httplib::Request& req,
                                                  std::initializer_list<const char*> known) {
    for (const auto& [k, v] : req.params) {
      bool ok = false;
      for (const char* n : known)
        ok = ok || k == n;
      if (!ok) return Status{1401, "Bad request - unknown API parameter name"};
    }
    return std::nullopt;
  }

  // `dataset` (HAPI 3) or `id` (HAPI 2), not both.
  static std::optional<Status> dataset_id(const httplib::Request& req, std::string& id) {
    const bool a = req.has_param("dataset"), b = req.has_param("id");
    if (a && b) return Status{1400, "Bad request - user input error: both dataset and id given"};
    if (!a && !b) return Status{1400, "Bad request - user input error: dataset= is required"};
    id = req.get_param_value(a ? "dataset" : "id");
    return std::nullopt;
  }

  void catalog(httplib::Response& res) const {
    nlohmann::json list = nlohmann::json::array();
    for (const Dataset& d : datasets)
      list.push_back({{"id", d.id}, {"title", d.title}});
    send_json(res, {}, {{"catalog", list}});
  }

  void info(const httplib::Request& req, httplib::Response& res) const {
    if (auto s = unknown_parameters(req, {"dataset", "id", "parameters", "resolve_references"}))
      return send_error(res, s->code, s->message);
    std::string id;
    if (auto s = dataset_id(req, id)) return send_error(res, s->code, s->message);
    const Dataset* d = find(id);
    if (!d) return send_error(res, 1406, "Bad request - unknown dataset id");
    std::vector<bool> selected;
    if (auto s = select(*d, req, selected)) return send_error(res, s->code, s->message);
    std::string error;
    auto store = open_store(error);
    if (!store) {
      spdlog::error("hapi: {}", error);
      return send_error(res, 1500, "Internal server error");
    }
    const nlohmann::json j = info_json(*d, selected, span(*store));
    res.status = 200;
    res.set_content(json_text(j, 1) + "\n", "application/json");
  }

  void data(const httplib::Request& req, httplib::Response& res) const {
    if (auto s = unknown_parameters(req, {"dataset", "id", "start", "stop", "time.min", "time.max",
                                          "parameters", "format", "include"}))
      return send_error(res, s->code, s->message);
    std::string id;
    if (auto s = dataset_id(req, id)) return send_error(res, s->code, s->message);
    const Dataset* d = find(id);
    if (!d) return send_error(res, 1406, "Bad request - unknown dataset id");
    const auto time_of = [&](const char* v3, const char* v2, std::optional<TimeNs>& out) -> int {
      const bool a = req.has_param(v3), b = req.has_param(v2);
      if (a == b) return 1;  // missing, or both
      out = parse_hapi_time(req.get_param_value(a ? v3 : v2));
      return out ? 0 : 2;
    };
    std::optional<TimeNs> start, stop;
    if (const int e = time_of("start", "time.min", start); e != 0)
      return send_error(res, 1402,
                        e == 1 ? "Bad request - error in start time: give one of start and time.min"
                               : "Bad request - error in start time");
    if (const int e = time_of("stop", "time.max", stop); e != 0)
      return send_error(res, 1403,
                        e == 1 ? "Bad request - error in stop time: give one of stop and time.max"
                               : "Bad request - error in stop time");
    if (*start >= *stop) return send_error(res, 1404, "Bad request - start time equal to or after stop time");
    std::vector<bool> selected;
    if (auto s = select(*d, req, selected)) return send_error(res, s->code, s->message);
    const std::string format = req.has_param("format") ? req.get_param_value("format") : "csv";
    if (format != "csv" && format != "json")
      return send_error(res, 1409, "Bad request - unsupported output format");
    bool header = format == "json";
    if (req.has_param("include")) {
      if (req.get_param_value("include") != "header")
        return send_error(res, 1410, "Bad request - unsupported include value");
      header = true;
    }
    auto st = std::make_shared<Stream>();
    std::string error;
    st->store = open_store(error);
    if (!st->store) {
      spdlog::error("hapi: {}", error);
      return send_error(res, 1500, "Internal server error");
    }
    const auto valid = span(*st->store);
    if (*stop <= valid.first || *start >= valid.second)
      return send_error(res, 1405,
                        fmt::format("Bad request - time outside valid range ({} to {})",
                                    time_text(valid.first), time_text(valid.second)));
    const std::int64_t cap = options.settings.max_rows;
    std::int64_t rows = 0;
    switch (d->kind) {
      case Kind::minutes:
        rows = st->store->count_minutes(options.station, *start, *stop);
        break;
      case Kind::comparison:
        rows = st->store->count_comparisons(options.station, *start, *stop);
        break;
      case Kind::offset:
        for (EstimateRow& e : st->store->estimates(options.station, *start, *stop))
          if (e.axis == d->axis) st->estimates.push_back(std::move(e));
        rows = static_cast<std::int64_t>(st->estimates.size());
        break;
      case Kind::storms:
        for (StormRow& s : st->store->storms(options.station, *start, *stop))
          if (s.onset >= *start && s.onset < *stop) st->storms.push_back(std::move(s));
        std::stable_sort(st->storms.begin(), st->storms.end(),
                         [](const StormRow& a, const StormRow& b) { return a.onset < b.onset; });
        rows = static_cast<std::int64_t>(st->storms.size());
        break;
      case Kind::kindex:
        for (KIndexRow& k : st->store->kindex(options.station, *start, *stop))
          if (k.source == d->axis) st->kindex.push_back(std::move(k));
        rows = static_cast<std::int64_t>(st->kindex.size());
        break;
    }
    if (rows < 0) return send_error(res, 1500, "Internal server error");
    if (rows > cap)
      return send_error(
          res, 1408,
          fmt::format("Bad request - too much time or data requested: {} rows, at most {} a request "
                      "([hapi] max_rows)",
                      rows, cap));
    const Status status = rows == 0 ? Status{1201, "OK - no data for time range"} : Status{};
    st->dataset = d;
    st->station = options.station;
    st->selected = selected;
    st->json = format == "json";
    st->cursor = *start;
    st->stop = *stop;
    st->rows_left = rows;
    if (header) {
      nlohmann::json h = info_json(*d, selected, valid);
      h["status"] = {{"code", status.code}, {"message", status.message}};
      h["format"] = format;
      if (st->json) {
        std::string text = json_text(h);
        text.pop_back();  // the closing brace: the data follow
        st->head = text + ",\"data\":[\n";
        st->tail = "\n]}\n";
      } else {
        const std::string text = json_text(h, 1);
        std::size_t b = 0;
        while (b < text.size()) {
          const std::size_t nl = text.find('\n', b);
          st->head += '#' + text.substr(b, nl == std::string::npos ? std::string::npos : nl - b) + '\n';
          if (nl == std::string::npos) break;
          b = nl + 1;
        }
      }
    }
    res.status = 200;
    res.set_header("X-HAPI-Status", fmt::format("{} {}", status.code, status.message));
    res.set_chunked_content_provider(
        st->json ? "application/json" : "text/csv",
        [st](std::size_t, httplib::DataSink& sink) { return next_chunk(*st, sink); });
  }

  // One chunk: a day of minutes or comparisons, or all of the (few) estimates or storms.
  static bool next_chunk(Stream& st, httplib::DataSink& sink) {
    std::string buf;
    if (!st.started) {
      buf = st.head;
      st.started = true;
    }
    RowWriter w(buf, st.json, st.selected, st.first_row);
    const Dataset& d = *st.dataset;
    bool done = false;
    if (d.kind == Kind::minutes || d.kind == Kind::comparison) {
      if (st.cursor >= st.stop || st.rows_left <= 0) {
        done = true;
      } else {
        const TimeNs to = std::min(st.stop, st.cursor + kNsPerDay);
        if (d.kind == Kind::minutes) {
          for (const MinuteRow& r : st.store->minutes(st.station, st.cursor, to)) {
            if (st.rows_left-- <= 0) break;
            write_minute(w, r, d.sensor);
          }
        } else {
          for (const ComparisonRow& r : st.store->comparisons(st.station, st.cursor, to)) {
            if (st.rows_left-- <= 0) break;
            write_comparison(w, r);
          }
        }
        st.cursor = to;
        done = st.cursor >= st.stop || st.rows_left <= 0;
      }
    } else {
      if (d.kind == Kind::offset)
        for (const EstimateRow& e : st.estimates)
          write_estimate(w, e);
      else if (d.kind == Kind::storms)
        for (const StormRow& s : st.storms)
          write_storm(w, s);
      else
        for (const KIndexRow& k : st.kindex)
          write_kindex(w, k);
      done = true;
    }
    if (done) buf += st.tail;
    if (!buf.empty() && !sink.write(buf.data(), buf.size())) return false;
    if (done) sink.done();
    return true;
  }
};

HapiServer::HapiServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HapiServer::~HapiServer() {
  stop();
}

void HapiServer::stop() {
  if (!impl_ || !impl_->server) return;
  impl_->server->stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

int HapiServer::port() const {
  return impl_->port;
}
bool HapiServer::tls() const {
  return impl_->tls;
}
std::uint64_t HapiServer::requests() const {
  return impl_->requests;
}

std::unique_ptr<HapiServer> HapiServer::start(const HapiServerOptions& options, std::string& error) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->datasets = make_datasets(options);
  const HapiSettings& s = options.settings;
  if (!s.token_file.empty()) {
    std::ifstream in(s.token_file);
    if (!in || !std::getline(in, impl->token)) {
      error = fmt::format("[hapi] token_file {}: cannot be read", s.token_file);
      return nullptr;
    }
    while (!impl->token.empty() && (impl->token.back() == '\r' || impl->token.back() == ' '))
      impl->token.pop_back();
    if (impl->token.size() < 16) {
      error = fmt::format("[hapi] token_file {}: the token (its first line) must be at least 16 characters",
                          s.token_file);
      return nullptr;
    }
  }
  {
    auto probe = impl->open_store(error);
    if (!probe) return nullptr;
  }
  if (!s.tls_cert.empty()) {
    auto ssl = std::make_unique<httplib::SSLServer>(s.tls_cert.c_str(), s.tls_key.c_str());
    if (!ssl->is_valid()) {
      error = fmt::format("[hapi] tls_cert {} / tls_key {}: not a certificate and key that load (PEM)",
                          s.tls_cert, s.tls_key);
      return nullptr;
    }
    impl->server = std::move(ssl);
    impl->tls = true;
  } else {
    impl->server = std::make_unique<httplib::Server>();
  }
  httplib::Server& srv = *impl->server;
  Impl* self = impl.get();
  srv.new_task_queue = [] { return new httplib::ThreadPool(8); };
  srv.set_payload_max_length(64 * 1024);
  srv.set_keep_alive_max_count(100);
  srv.set_pre_routing_handler([self](const httplib::Request& req, httplib::Response& res) {
    ++self->requests;
    res.set_header("Access-Control-Allow-Origin", "*");
    if (self->token.empty()) return httplib::Server::HandlerResponse::Unhandled;
    const std::string got = req.get_header_value("Authorization");
    const std::string want = "Bearer " + self->token;
    unsigned diff = got.size() == want.size() ? 0u : 1u;
    for (std::size_t i = 0; i < std::min(got.size(), want.size()); ++i)
      diff |= static_cast<unsigned>(got[i] ^ want[i]);
    if (diff == 0) return httplib::Server::HandlerResponse::Unhandled;
    res.status = 401;
    res.set_header("WWW-Authenticate", "Bearer realm=\"hapi\"");
    res.set_content(
        status_json({1400, "Bad request - a bearer token is required ([hapi] token_file)"}).dump() + "\n",
        "application/json");
    return httplib::Server::HandlerResponse::Handled;
  });
  srv.set_logger([self](const httplib::Request& req, const httplib::Response& res) {
    std::string query;
    for (const auto& [k, v] : req.params)
      query += (query.empty() ? "?" : "&") + k + "=" + v;
    spdlog::info("hapi: {} {} {}{} {}", req.remote_addr, req.method, req.path, query, res.status);
  });
  srv.Get("/hapi", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(
        "<!doctype html><title>moura HAPI</title><h1>moura HAPI server</h1><p>Endpoints: "
        "<a href=\"hapi/capabilities\">capabilities</a>, <a href=\"hapi/about\">about</a>, "
        "<a href=\"hapi/catalog\">catalog</a>, info?dataset=, data?dataset=&amp;start=&amp;stop=</p>\n",
        "text/html");
  });
  srv.Get("/hapi/capabilities", [](const httplib::Request&, httplib::Response& res) {
    send_json(res, {}, {{"outputFormats", nlohmann::json::array({"csv", "json"})}});
  });
  srv.Get("/hapi/about", [self](const httplib::Request&, httplib::Response& res) {
    send_json(res, {},
              {{"id", fmt::format("moura-{}", self->options.station)},
               {"title", fmt::format("moura: station {} (MOURA magnetometer)", self->options.station)},
               {"contact", "the station's operator"},
               {"description", fmt::format("moura {} serving its store: minutes, comparison with {}, dOFFSET "
                                           "estimates, storm events, the K index",
                                           kVersion, self->options.observatory)}});
  });
  srv.Get("/hapi/catalog", [self](const httplib::Request&, httplib::Response& res) { self->catalog(res); });
  srv.Get("/hapi/info",
          [self](const httplib::Request& req, httplib::Response& res) { self->info(req, res); });
  srv.Get("/hapi/data",
          [self](const httplib::Request& req, httplib::Response& res) { self->data(req, res); });
  srv.Get(R"(/hapi/.*)", [](const httplib::Request&, httplib::Response& res) {
    send_error(res, 1400, "Bad request - user input error: no such endpoint");
  });
  if (s.port == 0) {
    impl->port = srv.bind_to_any_port(s.listen);
  } else {
    impl->port = srv.bind_to_port(s.listen, s.port) ? s.port : -1;
  }
  if (impl->port <= 0) {
    error = fmt::format("[hapi] cannot listen on {}:{}", s.listen, s.port);
    return nullptr;
  }
  impl->thread = std::thread([self] { self->server->listen_after_bind(); });
  // stop() is a no-op until the loop runs: wait for it, so that a server stopped at once stops.
  for (int i = 0; i < 2000 && !srv.is_running(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  spdlog::info("hapi: serving {} on {}://{}:{}/hapi ({} datasets, at most {} rows a request{})",
               options.store_path, impl->tls ? "https" : "http", s.listen, impl->port, impl->datasets.size(),
               s.max_rows, impl->token.empty() ? "" : ", bearer token required");
  return std::unique_ptr<HapiServer>(new HapiServer(std::move(impl)));
}

}  // namespace moura
