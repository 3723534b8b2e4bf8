#include "intermagnet/reference_client.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include <fmt/format.h>

#include "core/text.hpp"

namespace moura::intermagnet {

namespace {

std::string date_of(std::int64_t day) {
  const CivilDate d = civil_from_days(day);
  return fmt::format("{:04d}-{:02d}-{:02d}", d.year, d.month, d.day);
}

std::string lower(std::string s) {
  for (char& c : s)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

std::string gin_data_url(const ClientConfig& c, std::int64_t first_day, int days) {
  return fmt::format(
      "{}/GINServices?Request=GetData&format=IAGA2002&testObsys=0&observatoryIagaCode={}&samplesPerDay=minute"
      "&orientation={}&publicationState={}&recordTermination=UNIX&dataStartDate={}&dataDuration={}",
      c.base_url, url_encode(c.observatory), url_encode(c.orientation), to_string(c.state),
      date_of(first_day), days);
}

std::string hapi_data_url(const ClientConfig& c, std::int64_t first_day, int days) {
  const std::string dataset = lower(c.observatory) + "/" + std::string(to_string(c.state)) + "/PT1M/xyzf";
  return fmt::format(
      "{}/hapi/data?dataset={}&parameters=Field_Vector&start={}T00:00:00Z&stop={}T00:00:00Z&format=csv",
      c.base_url, url_encode(dataset), date_of(first_day), date_of(first_day + days));
}

std::optional<Refusal> check_response(const HttpResponse& r) {
  if (!r.transport_ok) return Refusal{"no complete response: " + r.transport_error, true};
  std::string_view body = r.body;
  while (!body.empty() && std::isspace(static_cast<unsigned char>(body.front())))
    body.remove_prefix(1);
  const bool html = istarts_with(r.content_type, "text/html") || istarts_with(body, "<!doctype") ||
                    istarts_with(body, "<html") || istarts_with(body, "<?xml");
  if (r.status < 200 || r.status >= 300) {
    // 408, 429 and 5xx are the server's trouble, worth another try; other 4xx are ours.
    const bool retry = r.status == 408 || r.status == 429 || r.status >= 500;
    return Refusal{fmt::format("HTTP status {}", r.status), retry};
  }
  if (html)
    return Refusal{
        fmt::format("an HTML page (content type '{}') served with status {}", r.content_type, r.status)};
  if (body.empty()) return Refusal{"an empty body"};
  return std::nullopt;
}

ReferenceClient::ReferenceClient(ClientConfig config, Sleep sleep, Get get, std::uint64_t seed)
    : config_(std::move(config)), sleep_(std::move(sleep)), get_(std::move(get)), rng_(seed) {
  if (!sleep_) sleep_ = [](double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); };
  if (!get_) get_ = &http_get;
  config_.chunk_days = std::max(1, config_.chunk_days);
  config_.attempts = std::max(1, config_.attempts);
}

bool iaga_minutes(std::string_view text, const std::string& name, const std::string& observatory,
                  std::vector<ReferenceMinute>& minutes, iaga::Provenance& provenance, std::string& why) {
  iaga::Header header;
  std::vector<iaga::Record> records;
  iaga::Sink sink;
  sink.on_header = [&](const iaga::Header& h) { header = h; };
  sink.on_records = [&](std::span<const iaga::Record> b) {
    records.insert(records.end(), b.begin(), b.end());
  };
  const iaga::ReadResult rr = iaga::parse_text(text, name, sink);
  if (!rr) {
    why = "not IAGA-2002: " + rr.error->to_string();
    return false;
  }
  iaga::File f;
  f.path = name;
  f.header = header;
  iaga::XyzConverter conv;
  if (auto e = iaga::XyzConverter::make(header, f.data_type(), name, conv)) {
    why = e->to_string();
    return false;
  }
  for (const iaga::Record& rec : records) {
    const iaga::XyzSample s = conv.convert(rec);
    minutes.push_back({s.time, s.x, s.y, s.z, conv.scalar() == iaga::Scalar::f ? s.s : NAN});
  }
  f.records = std::move(records);
  provenance = iaga::provenance_of(f);
  if (!provenance.observatory.empty() && lower(provenance.observatory) != lower(observatory)) {
    why = fmt::format("{}: the data are of {}, not {}", name, provenance.observatory, observatory);
    return false;
  }
  return true;
}

bool ReferenceClient::accept(const HttpResponse& r, const std::string& url, FetchResult& out,
                             std::string& why) {
  std::vector<ReferenceMinute> minutes;
  if (config_.api == Api::gin) {
    if (!iaga_minutes(r.body, url, config_.observatory, minutes, out.provenance, why)) return false;
  } else {
    if (auto e = parse_hapi_csv(r.body, url, minutes)) {
      why = "not HAPI CSV: " + e->to_string();
      return false;
    }
    out.provenance.observatory = config_.observatory;
    out.provenance.interval_s = 60;
    out.provenance.source = url;
  }
  // Keep what lies in the requested days; count complete minutes per day.
  const TimeNs begin = out.first_day * kNsPerDay, end = (out.first_day + out.days) * kNsPerDay;
  out.minutes.clear();
  out.complete_minutes_per_day.assign(static_cast<std::size_t>(out.days), 0);
  for (const ReferenceMinute& m : minutes) {
    if (m.time < begin || m.time >= end) continue;
    out.minutes.push_back(m);
    if (std::isfinite(m.x) && std::isfinite(m.y) && std::isfinite(m.z))
      ++out.complete_minutes_per_day[static_cast<std::size_t>((m.time - begin) / kNsPerDay)];
  }
  out.body = r.body;
  return true;
}

FetchResult ReferenceClient::fetch_chunk(std::int64_t first_day, int days) {
  FetchResult out;
  out.first_day = first_day;
  out.days = days;
  const std::string url = config_.api == Api::gin ? gin_data_url(config_, first_day, days)
                                                  : hapi_data_url(config_, first_day, days);
  double delay = config_.backoff_initial_s;
  for (int attempt = 1; attempt <= config_.attempts; ++attempt) {
    const HttpResponse r = get_(url, config_.http);
    Attempt a{url, r.status, "ok", r.seconds, 0};
    std::string why;
    bool retryable = true;
    if (auto refusal = check_response(r)) {
      why = refusal->reason;
      retryable = refusal->retryable;
    } else if (accept(r, url, out, why)) {
      out.ok = true;
      out.error.reset();
      out.attempts.push_back(a);
      return out;
    }
    a.outcome = why;
    out.error = Error{url, 0, 0, "", why};
    if (!retryable || attempt == config_.attempts) {
      out.attempts.push_back(a);
      break;
    }
    std::uniform_real_distribution<double> u(1.0 - config_.backoff_jitter, 1.0);
    a.backoff_s = std::min(delay, config_.backoff_max_s) * u(rng_);
    out.attempts.push_back(a);
    sleep_(a.backoff_s);
    delay = std::min(delay * 2, config_.backoff_max_s);
  }
  return out;
}

std::vector<FetchResult> ReferenceClient::fetch_range(std::int64_t first_day, int days) {
  std::vector<FetchResult> out;
  for (int done = 0; done < days; done += config_.chunk_days)
    out.push_back(fetch_chunk(first_day + done, std::min(config_.chunk_days, days - done)));
  return out;
}

}  // namespace moura::intermagnet
