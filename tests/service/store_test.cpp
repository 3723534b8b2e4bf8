// The SQLite store on a real file: schema and migrations, round trips, publication-state upgrades,
// the writer thread, and a database locked by another connection.
#include "service/store.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "test_support.hpp"

namespace moura {
namespace {

using test::TempDir;

std::unique_ptr<Store> open_store(const std::filesystem::path& p) {
  std::string error;
  auto s = Store::open(p.string(), error);
  EXPECT_TRUE(s) << error;
  return s;
}

TimeNs t(const char* iso) {
  return *parse_iso8601(iso);
}

MinuteRow minute(TimeNs time, double x) {
  MinuteRow m;
  m.station = "TOLEDO";
  m.time = time;
  m.b1 = {x, -1089.5, 34981.2};
  m.b2 = {x + 1, NAN, 34982.2};
  m.tmp1 = 5.25;
  m.tmp2 = 5.5;
  m.coverage = 1;
  return m;
}

TEST(Store, CreatesTheSchemaInWalModeAndReadsBackWhatItKept) {
  TempDir dir;
  {
    auto s = open_store(dir / "moura.db");
    ASSERT_TRUE(s);
    EXPECT_EQ(s->schema_version(), kSchemaVersion);
    ASSERT_EQ(s->begin(), SQLITE_OK);
    for (int i = 0; i < 10; ++i)
      ASSERT_EQ(s->put_minute(minute(t("2013-02-21T00:00:00Z") + i * kNsPerMinute, i)), 0);
    ASSERT_EQ(s->commit(), SQLITE_OK);
  }
  auto s = open_store(dir / "moura.db");
  const auto rows = s->minutes("TOLEDO", t("2013-02-21T00:00:00Z"), t("2013-02-22T00:00:00Z"));
  ASSERT_EQ(rows.size(), 10u);
  EXPECT_DOUBLE_EQ(rows[3].b1[0], 3);
  EXPECT_DOUBLE_EQ(rows[3].b1[2], 34981.2);
  EXPECT_TRUE(std::isnan(rows[3].b2[1])) << "an absent value stays absent";
  EXPECT_EQ(*s->last_minute("TOLEDO"), t("2013-02-21T00:09:00Z"));
  EXPECT_FALSE(s->last_minute("ELSEWHERE"));
  sqlite3* db = nullptr;
  sqlite3_open((dir / "moura.db").c_str(), &db);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(Store, ABetterPublicationStateReplacesAMinuteAndAWorseOneDoesNot) {
  TempDir dir;
  auto s = open_store(dir / "moura.db");
  const TimeNs m = t("2013-06-28T12:00:00Z");
  ASSERT_EQ(s->put_reference({"SPT", m, 1, 2, 3, 4, "variation"}), 0);
  ASSERT_EQ(s->put_reference({"SPT", m, 10, 20, 30, 40, "definitive"}), 0);
  ASSERT_EQ(s->put_reference({"SPT", m, 100, 200, 300, 400, "variation"}), 0);
  const auto r = s->reference_minutes("SPT", m, m + 1);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_DOUBLE_EQ(r[0].x, 10);
  EXPECT_EQ(r[0].data_type, "definitive");
}

TEST(Store, StormsAreUpdatedAsTheyDevelopAndCountersAddUp) {
  TempDir dir;
  auto s = open_store(dir / "moura.db");
  StormRow storm{"TOLEDO", "moura1", t("2013-06-28T02:00:00Z"), t("2013-06-29T05:00:00Z"), 0, -120, "intense",
                 0,        0};
  ASSERT_EQ(s->put_storm(storm), 0);
  storm.end = t("2013-06-30T10:00:00Z");
  storm.delta_h_nt = -150;
  ASSERT_EQ(s->put_storm(storm), 0);
  auto storms = s->storms("TOLEDO", t("2013-06-29T00:00:00Z"), t("2013-06-30T00:00:00Z"));
  ASSERT_EQ(storms.size(), 1u);
  EXPECT_DOUBLE_EQ(storms[0].delta_h_nt, -150);
  EXPECT_EQ(storms[0].end, t("2013-06-30T10:00:00Z"));
  EXPECT_TRUE(s->storms("TOLEDO", t("2013-07-01T00:00:00Z"), t("2013-07-02T00:00:00Z")).empty());

  ASSERT_EQ(s->add_suppressions("TOLEDO", 15757, "Y2", "crc", 3), 0);
  ASSERT_EQ(s->add_suppressions("TOLEDO", 15757, "Y2", "crc", 4), 0);
  ASSERT_EQ(s->add_suppressions("TOLEDO", 15758, "Y2", "crc", 1), 0);
  const auto sup = s->suppressions("TOLEDO", 15757, 15758);
  ASSERT_EQ(sup.size(), 1u);
  EXPECT_EQ(std::get<2>(sup[0]), 8);

  ASSERT_EQ(s->put_state("offset_drift", "{\"n\":3}"), 0);
  ASSERT_EQ(s->put_state("offset_drift", "{\"n\":4}"), 0);
  EXPECT_EQ(*s->state("offset_drift"), "{\"n\":4}");
  EXPECT_FALSE(s->state("nothing"));
}

TEST(Store, ValuesAreBoundNeverSpliced) {
  TempDir dir;
  auto s = open_store(dir / "moura.db");
  MinuteRow m = minute(t("2013-02-21T00:00:00Z"), 1);
  m.station = "x'); DROP TABLE minutes; --";
  ASSERT_EQ(s->put_minute(m), 0);
  EXPECT_EQ(s->minutes(m.station, 0, t("2100-01-01T00:00:00Z")).size(), 1u);
}

TEST(Store, ADatabaseOfANewerSchemaIsRefused) {
  TempDir dir;
  sqlite3* db = nullptr;
  sqlite3_open((dir / "future.db").c_str(), &db);
  sqlite3_exec(db, "PRAGMA user_version=99", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  std::string error;
  EXPECT_FALSE(Store::open((dir / "future.db").string(), error));
  EXPECT_NE(error.find("schema version 99 is newer"), std::string::npos) << error;
}

TEST(Store, RetentionPrunesOldMinutesAndKeepsEstimates) {
  TempDir dir;
  auto s = open_store(dir / "moura.db");
  ASSERT_EQ(s->put_minute(minute(t("2013-01-01T00:00:00Z"), 1)), 0);
  ASSERT_EQ(s->put_minute(minute(t("2013-03-01T00:00:00Z"), 2)), 0);
  ASSERT_EQ(
      s->put_estimate({"TOLEDO", "X1", t("2013-01-01T00:00:00Z"), -3700, -0.0037, 1e-5, 2, 12, 100, "ok"}),
      0);
  EXPECT_EQ(s->prune(t("2013-02-01T00:00:00Z")), 1);
  EXPECT_EQ(s->minutes("TOLEDO", 0, t("2100-01-01T00:00:00Z")).size(), 1u);
  EXPECT_EQ(s->estimates("TOLEDO", 0, t("2100-01-01T00:00:00Z")).size(), 1u);
}

TEST(StoreWriter, CommitsQueuedWorkInBatches) {
  TempDir dir;
  {
    StoreWriter w(open_store(dir / "moura.db"));
    for (int i = 0; i < 5000; ++i) {
      const MinuteRow m = minute(t("2013-02-21T00:00:00Z") + i * kNsPerMinute, i);
      w.push([m](Store& s) { return s.put_minute(m); });
    }
    ASSERT_TRUE(w.flush(30));
    EXPECT_EQ(w.state(), "ok");
    EXPECT_EQ(w.backlog(), 0u);
  }
  auto s = open_store(dir / "moura.db");
  EXPECT_EQ(s->minutes("TOLEDO", 0, t("2100-01-01T00:00:00Z")).size(), 5000u);
}

TEST(StoreWriter, ALockedDatabaseIsReportedAndNothingQueuedIsLost) {
  TempDir dir;
  auto writer_store = open_store(dir / "moura.db");
  StoreWriter w(std::move(writer_store), 1'000'000, 0.2);
  // Another process's lock, held by another connection.
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open((dir / "moura.db").c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN EXCLUSIVE", nullptr, nullptr, nullptr), SQLITE_OK);
  for (int i = 0; i < 100; ++i) {
    const MinuteRow m = minute(t("2013-02-21T00:00:00Z") + i * kNsPerMinute, i);
    w.push([m](Store& s) { return s.put_minute(m); });
  }
  EXPECT_FALSE(w.flush(3.0));
  EXPECT_EQ(w.state(), "locked");
  EXPECT_EQ(w.backlog(), 100u);
  ASSERT_EQ(sqlite3_exec(other, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(other);
  ASSERT_TRUE(w.flush(10.0));
  EXPECT_EQ(w.state(), "ok");
  auto s = open_store(dir / "moura.db");
  EXPECT_EQ(s->minutes("TOLEDO", 0, t("2100-01-01T00:00:00Z")).size(), 100u);
}

}  // namespace
}  // namespace moura
