// Reference synchronisation against a real HTTP server on 127.0.0.1 and a real SQLite file: first
// fill, an outage backfilled, a partial day completed, a better publication state taken, a restart
// that resumes without fetching again.
#include "service/reference_sync.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>

#include "support/http_server.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

using moura::HttpReply;
using moura::HttpServer;
using test::TempDir;

TimeNs t(const char* iso) {
  return *parse_iso8601(iso);
}

struct Fixture {
  TempDir dir;
  std::map<std::string, std::string> days;  // "2003-10-29" -> body
  std::atomic<bool> down{false};
  std::atomic<int> requests{0};
  HttpServer server{[this](const std::string& target) {
    ++requests;
    if (down) return HttpReply{503, "text/plain", "maintenance"};
    for (const auto& [date, body] : days)
      if (target.find("dataStartDate=" + date) != std::string::npos)
        return HttpReply{200, "text/plain", body};
    // A day the observatory has nothing for: the header and the column line, no records.
    const std::string& any = days.begin()->second;
    return HttpReply{200, "text/plain", any.substr(0, any.find('\n', any.find("DATE ")) + 1)};
  }};

  Fixture() {
    for (const char* d : {"29", "30", "31"})
      days[std::string("2003-10-") + d] =
          test::read_all(test::iaga_data(std::string("esk200310") + d + "dmin.min"));
  }
  intermagnet::ClientConfig client_config() const {
    intermagnet::ClientConfig c;
    c.base_url = server.base_url();
    c.observatory = "ESK";
    c.attempts = 1;
    return c;
  }
  std::unique_ptr<Store> store() {
    std::string error;
    auto s = Store::open((dir / "moura.db").string(), error);
    EXPECT_TRUE(s) << error;
    return s;
  }
};

ReferenceSyncConfig sync_config() {
  ReferenceSyncConfig c;
  c.backfill_days = 2;
  c.min_refetch_interval_s = 600;
  return c;
}

TEST(ReferenceSync, FillsTheBackfillWindowAndAfterARestartFetchesNothingAgain) {
  MOURA_REQUIRE_SHARED();
  Fixture f;
  {
    auto reader = f.store();
    StoreWriter writer(f.store());
    intermagnet::ReferenceClient client(f.client_config());
    ReferenceSync sync(
        client, *reader, [&](StoreWriter::Work w) { writer.push(std::move(w)); }, sync_config());
    const auto p = sync.poll(t("2003-10-31T23:59:30Z"));
    EXPECT_EQ(p.requests, 3);
    EXPECT_EQ(p.failures, 0);
    EXPECT_EQ(p.minutes.size(), 3u * 1440u);
    EXPECT_TRUE(sync.poll(t("2003-10-31T23:59:50Z")).days_fetched.empty()) << "complete definitive days stay";
    ASSERT_TRUE(writer.flush(10));
  }
  auto s = f.store();
  EXPECT_EQ(s->reference_minutes("ESK", t("2003-10-29T00:00:00Z"), t("2003-11-01T00:00:00Z")).size(), 4320u);
  EXPECT_EQ(s->fetch_days("ESK").size(), 3u);
  EXPECT_EQ(s->fetch_log(0, t("2100-01-01T00:00:00Z")).size(), 3u);
  // Restart: the cursors come from the store.
  intermagnet::ReferenceClient client(f.client_config());
  StoreWriter writer(f.store());
  ReferenceSync again(
      client, *s, [&](StoreWriter::Work w) { writer.push(std::move(w)); }, sync_config());
  const int before = f.requests;
  EXPECT_TRUE(again.plan(t("2003-10-31T23:59:59Z")).empty());
  EXPECT_EQ(again.poll(t("2003-10-31T23:59:59Z")).requests, 0);
  EXPECT_EQ(f.requests, before);
}

TEST(ReferenceSync, AnOutageIsBackfilledWhenTheServerReturns) {
  MOURA_REQUIRE_SHARED();
  Fixture f;
  auto reader = f.store();
  StoreWriter writer(f.store());
  intermagnet::ReferenceClient client(f.client_config(), [](double) {});
  ReferenceSync sync(
      client, *reader, [&](StoreWriter::Work w) { writer.push(std::move(w)); }, sync_config());
  f.down = true;
  auto p = sync.poll(t("2003-10-31T12:00:00Z"));
  EXPECT_EQ(p.failures, 3);
  EXPECT_NE(p.last_error.find("503"), std::string::npos);
  f.down = false;
  p = sync.poll(t("2003-10-31T12:01:00Z"));
  EXPECT_EQ(p.failures, 0);
  EXPECT_EQ(p.days_fetched.size(), 3u) << "every day missed in the outage";
  ASSERT_TRUE(writer.flush(10));
  EXPECT_EQ(reader->reference_minutes("ESK", 0, t("2100-01-01T00:00:00Z")).size(), 4320u);
  EXPECT_EQ(reader->fetch_log(0, t("2100-01-01T00:00:00Z")).size(), 6u) << "failures are logged too";
}

TEST(ReferenceSync, APartialDayIsCompletedLaterButNotHammered) {
  MOURA_REQUIRE_SHARED();
  Fixture f;
  const std::string full = f.days["2003-10-30"];
  f.days["2003-10-30"] = full.substr(0, full.find("2003-10-30 10:00:00.000"));
  auto reader = f.store();
  StoreWriter writer(f.store());
  intermagnet::ReferenceClient client(f.client_config());
  ReferenceSync sync(
      client, *reader, [&](StoreWriter::Work w) { writer.push(std::move(w)); }, sync_config());
  sync.poll(t("2003-10-31T12:00:00Z"));
  EXPECT_EQ(sync.cursors().at(t("2003-10-30T00:00:00Z") / kNsPerDay).minutes, 600);
  f.days["2003-10-30"] = full;
  EXPECT_TRUE(sync.poll(t("2003-10-31T12:05:00Z")).days_fetched.empty()) << "within min_refetch_interval";
  const auto p = sync.poll(t("2003-10-31T12:11:00Z"));
  ASSERT_EQ(p.days_fetched.size(), 1u);
  EXPECT_EQ(sync.cursors().at(t("2003-10-30T00:00:00Z") / kNsPerDay).minutes, 1440);
  ASSERT_TRUE(writer.flush(10));
  EXPECT_EQ(reader->reference_minutes("ESK", t("2003-10-30T00:00:00Z"), t("2003-10-31T00:00:00Z")).size(),
            1440u);
}

TEST(ReferenceSync, ABetterPublicationStateReplacesTheStoredDay) {
  MOURA_REQUIRE_SHARED();
  Fixture f;
  const std::string definitive = f.days["2003-10-29"];
  std::string variation = definitive;
  const std::string from = " Data Type              Definitive", to = " Data Type              Variation ";
  variation.replace(variation.find(from), from.size(), to);
  f.days = {{"2003-10-29", variation}};
  auto reader = f.store();
  StoreWriter writer(f.store());
  intermagnet::ReferenceClient client(f.client_config());
  ReferenceSyncConfig c = sync_config();
  c.backfill_days = 1;
  c.recheck_complete_after_s = 3600;
  ReferenceSync sync(
      client, *reader, [&](StoreWriter::Work w) { writer.push(std::move(w)); }, c);
  sync.poll(t("2003-10-29T23:59:59Z"));
  ASSERT_TRUE(writer.flush(10));
  EXPECT_EQ(reader->reference_minutes("ESK", 0, t("2100-01-01T00:00:00Z")).at(0).data_type, "variation");
  f.days = {{"2003-10-29", definitive}};
  const std::int64_t day29 = t("2003-10-29T00:00:00Z") / kNsPerDay;
  const auto early = sync.plan(t("2003-10-30T00:30:00Z"));
  EXPECT_EQ(std::count(early.begin(), early.end(), day29), 0) << "not yet due for a recheck";
  // The next day: the complete variation day is re-checked and the definitive one replaces it.
  const auto p = sync.poll(t("2003-10-30T01:00:00Z"));
  ASSERT_EQ(p.failures, 0) << p.last_error;
  EXPECT_EQ(std::count(p.days_fetched.begin(), p.days_fetched.end(), day29), 1);
  ASSERT_TRUE(writer.flush(10));
  const auto rows = reader->reference_minutes("ESK", t("2003-10-29T00:00:00Z"), t("2003-10-30T00:00:00Z"));
  ASSERT_EQ(rows.size(), 1440u);
  EXPECT_EQ(rows[0].data_type, "definitive");
  EXPECT_EQ(sync.cursors().at(t("2003-10-29T00:00:00Z") / kNsPerDay).data_type, "definitive");
}

}  // namespace
}  // namespace moura
