// The INTERMAGNET client against a real HTTP server on 127.0.0.1 that also misbehaves.
#include "intermagnet/reference_client.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>

#include "support/http_server.hpp"
#include "test_support.hpp"

namespace moura::intermagnet {
namespace {

using moura::HttpReply;
using moura::HttpServer;

std::int64_t day_of(const char* iso) {
  return *parse_iso8601(iso) / kNsPerDay;
}

ClientConfig config_for(const HttpServer& s, const std::string& obs = "ESK") {
  ClientConfig c;
  c.base_url = s.base_url();
  c.observatory = obs;
  c.attempts = 4;
  c.backoff_initial_s = 1;
  c.http.connect_timeout_s = 2;
  c.http.total_timeout_s = 5;
  c.http.stall_time_s = 1;
  return c;
}

// The client keeps the function it is given, which points at this object: `fn` on a named Slept
// only (a temporary's `delays` would be gone before the first sleep).
struct Slept {
  std::vector<double> delays;
  ReferenceClient::Sleep fn() & {
    return [this](double s) { delays.push_back(s); };
  }
};

std::string esk_day() {
  return test::read_all(test::iaga_data("esk20031029dmin.min"));
}

TEST(ReferenceClient, FetchesADayOfIaga2002AndConvertsIt) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  HttpServer server([&](const std::string&) { return HttpReply{200, "text/plain;charset=UTF-8", body}; });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  ASSERT_TRUE(r.ok) << r.error->to_string();
  ASSERT_EQ(r.minutes.size(), 1440u);
  EXPECT_DOUBLE_EQ(r.minutes[0].x, 17366.40);
  EXPECT_DOUBLE_EQ(r.minutes[0].f, 49354.70);
  EXPECT_EQ(r.complete_minutes_per_day, std::vector<int>{1440});
  EXPECT_EQ(r.provenance.observatory, "ESK");
  EXPECT_EQ(r.provenance.data_type, iaga::DataType::definitive);
  ASSERT_EQ(server.requests().size(), 1u);
  const std::string q = server.requests()[0];
  EXPECT_NE(q.find("/GINServices?Request=GetData&format=IAGA2002"), std::string::npos) << q;
  EXPECT_NE(q.find("observatoryIagaCode=ESK"), std::string::npos);
  EXPECT_NE(q.find("publicationState=adj-or-rep"), std::string::npos);
  EXPECT_NE(q.find("dataStartDate=2003-10-29&dataDuration=1"), std::string::npos);
  EXPECT_TRUE(slept.delays.empty());
}

TEST(ReferenceClient, RetriesServerErrorsWithGrowingJitteredBackoff) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  std::atomic<int> n{0};
  HttpServer server([&](const std::string&) {
    return ++n <= 3 ? HttpReply{503, "text/plain", "busy"} : HttpReply{200, "text/plain", body};
  });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn(), {}, 7);
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  ASSERT_TRUE(r.ok);
  ASSERT_EQ(r.attempts.size(), 4u);
  EXPECT_EQ(r.attempts[0].status, 503);
  EXPECT_EQ(r.attempts[0].outcome, "HTTP status 503");
  ASSERT_EQ(slept.delays.size(), 3u);
  // Delays drawn from [d/2, d] for d = 1, 2, 4 s.
  for (std::size_t i = 0; i < 3; ++i) {
    const double d = std::pow(2.0, static_cast<double>(i));
    EXPECT_GE(slept.delays[i], d * 0.5);
    EXPECT_LE(slept.delays[i], d);
  }
}

TEST(ReferenceClient, AnHtmlPageServedWith200IsNotData) {
  HttpServer server([&](const std::string&) {
    return HttpReply{200, "text/html", "<!DOCTYPE html><html><body>Maintenance</body></html>"};
  });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.attempts.size(), 4u);
  EXPECT_NE(r.error->reason.find("HTML page"), std::string::npos) << r.error->reason;
  // Even when it claims to be text.
  HttpServer liar([&](const std::string&) { return HttpReply{200, "text/plain", "\n  <html>oops</html>"}; });
  ReferenceClient c2(config_for(liar), slept.fn());
  EXPECT_FALSE(c2.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1).ok);
}

TEST(ReferenceClient, ClientErrorsAreNotRetried) {
  HttpServer server([&](const std::string&) { return HttpReply{404, "text/plain", "no such observatory"}; });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.attempts.size(), 1u);
  EXPECT_TRUE(slept.delays.empty());
}

TEST(ReferenceClient, TruncatedBodiesAndSilentClosesAreRetried) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  std::atomic<int> n{0};
  HttpServer server([&](const std::string&) {
    const int k = ++n;
    if (k == 1) return HttpReply{200, "text/plain", body, HttpReply::Mode::truncate};
    if (k == 2) return HttpReply{200, "text/plain", body, HttpReply::Mode::close_silently};
    return HttpReply{200, "text/plain", body};
  });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  ASSERT_TRUE(r.ok);
  ASSERT_EQ(r.attempts.size(), 3u);
  EXPECT_NE(r.attempts[0].outcome.find("no complete response"), std::string::npos) << r.attempts[0].outcome;
  EXPECT_NE(r.attempts[1].outcome.find("no complete response"), std::string::npos) << r.attempts[1].outcome;
  EXPECT_EQ(r.minutes.size(), 1440u);
}

TEST(ReferenceClient, AStalledServerIsAbandonedWithinTheStallLimit) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  HttpServer server([&](const std::string&) {
    HttpReply r{200, "text/plain", body, HttpReply::Mode::stall};
    r.stall_ms = 4000;
    return r;
  });
  ClientConfig c = config_for(server);
  c.attempts = 1;
  Slept slept;
  ReferenceClient client(c, slept.fn());
  const auto t0 = std::chrono::steady_clock::now();
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_FALSE(r.ok);
  EXPECT_LT(s, 3.5) << "the stall limit (1 s) must end the transfer, not the server";
  EXPECT_NE(r.error->reason.find("stalled"), std::string::npos) << r.error->reason;
}

TEST(ReferenceClient, ASlowButLiveServerIsWaitedFor) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  HttpServer server([&](const std::string&) {
    HttpReply r{200, "text/plain", body};
    r.delay_ms = 400;
    return r;
  });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  EXPECT_TRUE(r.ok);
  EXPECT_GE(r.attempts[0].seconds, 0.35);
}

TEST(ReferenceClient, PartialDaysAreCountedAndOtherObservatoriesRefused) {
  MOURA_REQUIRE_SHARED();
  std::string body = esk_day();
  body = body.substr(0, body.find("2003-10-29 10:00:00.000"));  // the morning only
  HttpServer server([&](const std::string&) { return HttpReply{200, "text/plain", body}; });
  Slept slept;
  ReferenceClient client(config_for(server), slept.fn());
  FetchResult r = client.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.complete_minutes_per_day, std::vector<int>{600});
  ReferenceClient spt(config_for(server, "SPT"), slept.fn());
  r = spt.fetch_chunk(day_of("2003-10-29T00:00:00Z"), 1);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error->reason.find("not SPT"), std::string::npos);
}

TEST(ReferenceClient, LongRangesAreChunked) {
  MOURA_REQUIRE_SHARED();
  const std::string body = esk_day();
  HttpServer server([&](const std::string&) { return HttpReply{200, "text/plain", body}; });
  ClientConfig c = config_for(server);
  c.chunk_days = 2;
  Slept slept;
  ReferenceClient client(c, slept.fn());
  const auto results = client.fetch_range(day_of("2003-10-28T00:00:00Z"), 5);
  ASSERT_EQ(results.size(), 3u);
  const auto reqs = server.requests();
  ASSERT_EQ(reqs.size(), 3u);
  EXPECT_NE(reqs[0].find("dataStartDate=2003-10-28&dataDuration=2"), std::string::npos);
  EXPECT_NE(reqs[1].find("dataStartDate=2003-10-30&dataDuration=2"), std::string::npos);
  EXPECT_NE(reqs[2].find("dataStartDate=2003-11-01&dataDuration=1"), std::string::npos);
  // The 29th lies in the first chunk: only its minutes are kept, counted on the right day.
  EXPECT_EQ(results[0].complete_minutes_per_day, (std::vector<int>{0, 1440}));
  EXPECT_TRUE(results[1].minutes.empty());
}

TEST(ReferenceClient, HapiCsv) {
  const std::string body =
      "2013-06-28T00:00:00.000Z,26123.40,-1089.50,34981.20\n"
      "2013-06-28T00:01:00.000Z,26123.50,99999.00,34981.30\n"
      "2013-06-28T00:02:00.000Z,26123.60,-1089.70,34981.40\n";
  HttpServer server([&](const std::string&) { return HttpReply{200, "text/csv", body}; });
  ClientConfig c = config_for(server, "SPT");
  c.api = Api::hapi;
  Slept slept;
  ReferenceClient client(c, slept.fn());
  const FetchResult r = client.fetch_chunk(day_of("2013-06-28T00:00:00Z"), 1);
  ASSERT_TRUE(r.ok) << r.error->to_string();
  ASSERT_EQ(r.minutes.size(), 3u);
  EXPECT_TRUE(std::isnan(r.minutes[1].y));
  EXPECT_EQ(r.complete_minutes_per_day, std::vector<int>{2});
  const std::string q = server.requests().at(0);
  EXPECT_NE(q.find("/hapi/data?dataset=spt%2Fadj-or-rep%2FPT1M%2Fxyzf&parameters=Field_Vector"),
            std::string::npos)
      << q;
  EXPECT_NE(q.find("start=2013-06-28T00:00:00Z&stop=2013-06-29T00:00:00Z&format=csv"), std::string::npos)
      << q;

  std::vector<ReferenceMinute> out;
  const auto e = parse_hapi_csv("2013-06-28T00:00:00Z,1,2,x3\n", "h.csv", out);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->to_string(), "h.csv:1:26: field 4: 'x3' is not a number");
  out.clear();
  const auto two_signs = parse_hapi_csv("2013-06-28T00:00:00Z,1,+-2,3\n", "h.csv", out);
  ASSERT_TRUE(two_signs);
  EXPECT_EQ(two_signs->to_string(), "h.csv:1:24: field 3: '+-2' is not a number");
  out.clear();
  EXPECT_FALSE(parse_hapi_csv("2013-06-28T00:00:00Z,+1,2,3\n", "h.csv", out));  // one '+' is a number
}

}  // namespace
}  // namespace moura::intermagnet
