// `moura fetch`: download one-minute data of an observatory from INTERMAGNET into day files
// (IAGA-2002), with the same client the service uses, and a log of every attempt.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "intermagnet/iaga2002.hpp"
#include "intermagnet/reference_client.hpp"
#include "service/atomic_file.hpp"
#include "service/cli/command.hpp"

namespace moura::cli {

namespace {

namespace im = moura::intermagnet;

struct FetchOptions {
  std::string observatory = "SPT";
  std::string start;
  int days = 1;
  std::string base_url = im::ClientConfig{}.base_url;
  std::string api = "gin";
  std::string state = "adj-or-rep";
  int chunk_days = 1;
  int attempts = 5;
  double timeout_s = 120;
  std::string out;
};

char type_letter(iaga::DataType t) {
  switch (t) {
    case iaga::DataType::variation:
      return 'v';
    case iaga::DataType::provisional:
      return 'p';
    case iaga::DataType::quasi_definitive:
      return 'q';
    case iaga::DataType::definitive:
      return 'd';
    case iaga::DataType::unknown:
      break;
  }
  return 'v';
}

std::string to_lower(std::string s) {
  for (char& ch : s)
    ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

std::string header_line(const std::string& label, const std::string& value) {
  return fmt::format(" {:<23}{:<45}|\n", label, value);
}

// The records of a chunk, as IAGA-2002 text per day: GIN's own header and native elements are kept;
// HAPI's X Y Z F get a header of their own.
std::map<std::int64_t, std::string> day_files(const im::FetchResult& r, const FetchOptions& o,
                                              std::string& why) {
  std::map<std::int64_t, std::string> out;
  iaga::Header header;
  std::vector<iaga::Record> records;
  if (o.api == "gin") {
    iaga::Sink sink;
    sink.on_header = [&](const iaga::Header& h) { header = h; };
    sink.on_records = [&](std::span<const iaga::Record> b) {
      records.insert(records.end(), b.begin(), b.end());
    };
    const auto rr = iaga::parse_text(r.body, "response", sink);
    if (!rr) {
      why = rr.error->to_string();
      return out;
    }
  } else {
    const std::string text =
        header_line("Format", "IAGA-2002") + header_line("Source of Data", "INTERMAGNET (HAPI)") +
        header_line("IAGA CODE", o.observatory) + header_line("Reported", "XYZF") +
        header_line("Data Interval Type", "1-minute") +
        header_line("Data Type", o.state == "definitive" ? "definitive" : "provisional") +
        iaga::standard_column_line(o.observatory, {"X", "Y", "Z", "F"}, 4) + "\n";
    iaga::Sink sink;
    sink.on_header = [&](const iaga::Header& h) { header = h; };
    iaga::parse_text(text, "hapi", sink);
    header.layout.columns = 4;
    for (const im::ReferenceMinute& m : r.minutes) {
      iaga::Record rec;
      rec.time = m.time;
      rec.value = {m.x, m.y, m.z, m.f};
      for (std::size_t k = 0; k < 4; ++k)
        rec.gap[k] = std::isfinite(rec.value[k]) ? iaga::Gap::present : iaga::Gap::missing;
      records.push_back(rec);
    }
  }
  std::map<std::int64_t, std::vector<iaga::Record>> by_day;
  for (const iaga::Record& rec : records)
    by_day[floor_div(rec.time, kNsPerDay)].push_back(rec);
  for (const auto& [day, recs] : by_day)
    out[day] = iaga::write_text(header, recs);
  return out;
}

int run_fetch(const FetchOptions& o) {
  const auto start = parse_iso8601(o.start + "T00:00:00Z");
  if (!start) {
    fmt::print(stderr, "--start: '{}' is not a date YYYY-MM-DD\n", o.start);
    return kBadInput;
  }
  im::ClientConfig c;
  c.base_url = o.base_url;
  c.api = *im::api_from_string(o.api);
  c.observatory = o.observatory;
  c.state = *im::publication_state_from_string(o.state);
  c.chunk_days = o.chunk_days;
  c.attempts = o.attempts;
  c.http.total_timeout_s = o.timeout_s;
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec) {
    fmt::print(stderr, "{}: {}\n", o.out, ec.message());
    return kFailure;
  }
  im::ReferenceClient client(c);
  std::ofstream log(std::filesystem::path(o.out) / "fetch-log.jsonl", std::ios::app);
  int failed = 0, written = 0;
  const std::int64_t first_day = *start / kNsPerDay;
  for (int done = 0; done < o.days; done += c.chunk_days) {
    const int n = std::min(c.chunk_days, o.days - done);
    const im::FetchResult r = client.fetch_chunk(first_day + done, n);
    for (const im::Attempt& a : r.attempts)
      log << json_text(nlohmann::json{{"url", a.url},
                                      {"status", a.status},
                                      {"outcome", a.outcome},
                                      {"seconds", a.seconds},
                                      {"backoff_s", a.backoff_s}})
          << "\n";
    if (!r.ok) {
      ++failed;
      fmt::print(stderr, "{} day(s) from {}: failed after {} attempt(s): {}\n", n,
                 format_iso8601((first_day + done) * kNsPerDay).substr(0, 10), r.attempts.size(),
                 r.error->reason);
      continue;
    }
    std::string why;
    for (const auto& [day, text] : day_files(r, o, why)) {
      const CivilDate d = civil_from_days(day);
      const std::string name = fmt::format("{}{:04d}{:02d}{:02d}{}min.min", to_lower(o.observatory), d.year,
                                           d.month, d.day, type_letter(r.provenance.data_type));
      if (auto e = write_file_atomically((std::filesystem::path(o.out) / name).string(), text)) {
        fmt::print(stderr, "{}\n", *e);
        return kFailure;
      }
      ++written;
    }
    if (!why.empty()) fmt::print(stderr, "{}\n", why);
    for (std::size_t i = 0; i < r.complete_minutes_per_day.size(); ++i)
      if (r.complete_minutes_per_day[i] < 1440)
        fmt::print(stderr, "{}: partial day, {} of 1440 minutes\n",
                   format_iso8601((r.first_day + static_cast<std::int64_t>(i)) * kNsPerDay).substr(0, 10),
                   r.complete_minutes_per_day[i]);
  }
  fmt::print("{} day file(s) written to {}; {} request(s) failed\n", written, o.out, failed);
  return failed == 0 ? kOk : kFailure;
}

}  // namespace

void add_fetch_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<FetchOptions>();
  CLI::App* cmd = app.add_subcommand("fetch",
                                     "download one-minute observatory data from INTERMAGNET (GIN or HAPI) "
                                     "into IAGA-2002 day files, logging every attempt");
  cmd->add_option("--observatory", o->observatory, "IAGA code")->capture_default_str();
  cmd->add_option("--start", o->start, "first day, YYYY-MM-DD")->required();
  cmd->add_option("--days", o->days, "number of days")->check(CLI::Range(1, 3660))->capture_default_str();
  cmd->add_option("--base-url", o->base_url, "the GIN_V1 base URL")->capture_default_str();
  cmd->add_option("--api", o->api, "gin (IAGA-2002) or hapi (CSV)")
      ->check(CLI::IsMember({"gin", "hapi"}))
      ->capture_default_str();
  cmd->add_option("--state", o->state, "publication state")
      ->check(CLI::IsMember({"best-avail", "definitive", "quasi-def", "adjusted", "reported", "adj-or-rep"}))
      ->capture_default_str();
  cmd->add_option("--chunk-days", o->chunk_days, "days per request")
      ->check(CLI::Range(1, 366))
      ->capture_default_str();
  cmd->add_option("--attempts", o->attempts, "attempts per request")
      ->check(CLI::Range(1, 20))
      ->capture_default_str();
  cmd->add_option("--timeout", o->timeout_s, "total timeout per request, s")->capture_default_str();
  cmd->add_option("--out", o->out, "output folder (day files and fetch-log.jsonl)")->required();
  cmd->callback([o, &exit_code] { exit_code = run_fetch(*o); });
}

}  // namespace moura::cli
