// The INTERMAGNET client: one-minute data of a reference observatory from the GIN web service
// (GetData, IAGA-2002) or its HAPI interface (CSV), over `http_get`. Every response is checked
// (status, content type, body) before a value is taken from it; failures are retried with
// exponential back-off and jitter; every attempt is recorded for the fetch log.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.hpp"
#include "core/time.hpp"
#include "intermagnet/frame.hpp"
#include "intermagnet/hapi_csv.hpp"
#include "intermagnet/http.hpp"

namespace moura::intermagnet {

enum class Api { gin, hapi };
std::string_view to_string(Api api);
std::optional<Api> api_from_string(std::string_view s);

// GIN publication states (docs/architecture.md §6).
enum class PublicationState { best_avail, definitive, quasi_def, adjusted, reported, adj_or_rep };
std::string_view to_string(PublicationState s);
std::optional<PublicationState> publication_state_from_string(std::string_view s);

struct ClientConfig {
  std::string base_url = "https://imag-data.bgs.ac.uk/GIN_V1";  // the GIN; tests point it at 127.0.0.1
  Api api = Api::gin;
  std::string observatory = "SPT";
  PublicationState state = PublicationState::adj_or_rep;
  std::string orientation = "Native";  // GIN: Native, XYZF or HDZF (always converted to X Y Z here)
  int chunk_days = 1;                  // days per request; longer ranges are split
  int attempts = 5;                    // per request, the first included
  double backoff_initial_s = 2;
  double backoff_max_s = 300;
  double backoff_jitter = 0.5;  // each delay is drawn from [d·(1−jitter), d]
  HttpOptions http;
  bool operator==(const ClientConfig&) const = default;
};

struct Attempt {
  std::string url;
  long status = 0;
  std::string outcome;  // "ok", or why it failed
  double seconds = 0;
  double backoff_s = 0;  // the delay taken after it (0 for the last)
};

// The result of one request (a chunk of days).
struct FetchResult {
  std::int64_t first_day = 0;  // days since the epoch
  int days = 0;
  bool ok = false;
  std::optional<Error> error;  // the last failure, when !ok
  std::vector<Attempt> attempts;
  std::vector<ReferenceMinute> minutes;  // in time order, within [first_day, first_day + days)
  iaga::Provenance provenance;           // GIN only: from the IAGA-2002 header
  std::string body;                      // the accepted body (IAGA-2002 or CSV), for archiving
  // Minutes with all three components, per day of the chunk (1440 = a complete day).
  std::vector<int> complete_minutes_per_day;
};

std::string gin_data_url(const ClientConfig& c, std::int64_t first_day, int days);
std::string hapi_data_url(const ClientConfig& c, std::int64_t first_day, int days);

// Checks an HTTP response for data: a 2xx status, not an HTML page (whatever the status), a body.
// Returns the reason it is not data, and whether trying again may help.
struct Refusal {
  std::string reason;
  bool retryable = true;
};
std::optional<Refusal> check_response(const HttpResponse& r);

// The minutes of an IAGA-2002 text as a GIN response is taken (X Y Z, and F when the file reports it), in
// the text's order, with its provenance; the file's IAGA code must be `observatory`'s. False with `why`
// (located: `name`, line, field). The service's client and `moura reprocess`'s day files both read so.
bool iaga_minutes(std::string_view text, const std::string& name, const std::string& observatory,
                  std::vector<ReferenceMinute>& minutes, iaga::Provenance& provenance, std::string& why);

class ReferenceClient {
 public:
  using Sleep = std::function<void(double seconds)>;
  using Get = std::function<HttpResponse(const std::string& url, const HttpOptions&)>;

  // `sleep` and `get` default to the real ones; `seed` makes the jitter reproducible.
  explicit ReferenceClient(ClientConfig config, Sleep sleep = {}, Get get = {}, std::uint64_t seed = 1);

  const ClientConfig& config() const { return config_; }
  // One request for up to chunk_days days, with retries.
  FetchResult fetch_chunk(std::int64_t first_day, int days);
  // [first_day, first_day + days), split into chunks; one result per chunk.
  std::vector<FetchResult> fetch_range(std::int64_t first_day, int days);

 private:
  bool accept(const HttpResponse& r, const std::string& url, FetchResult& out, std::string& why);
  ClientConfig config_;
  Sleep sleep_;
  Get get_;
  std::mt19937_64 rng_;
};

}  // namespace moura::intermagnet
