// `moura reprocess` (docs/reprocess.md): a raw journal written as the service writes it (RawJournal, the
// simulator's frames at 1 Hz, its transmission errors included) and the synthetic observatory's IAGA-2002
// day files, reprocessed into real SQLite stores: two month runs in separate processes equal one pass,
// byte for byte (`moura store compare`, reports included); a month twice is a no-op, out of order refused;
// a damaged journal line is counted as live and located, a missing reference day goes unmatched, a damaged
// reference file stops the run with a located error and a run after the fix equals the clean one.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "fusion/reference_field.hpp"
#include "fusion/simulator.hpp"
#include "service/journal.hpp"
#include "service/serve_support.hpp"
#include "service/synthetic_reference.hpp"
#include "support/simulated_journal.hpp"

namespace moura {
namespace {

namespace fs = std::filesystem;
using namespace test;

// Month 1: 2013-01-31 from 12:00; month 2: 2013-02-01 and 2013-02-02 to 01:00 (the reports of 01-31 and
// 02-01 are due in month 2, the first across the runs' boundary).
const TimeNs kFirst = *parse_iso8601("2013-01-31T12:00:00Z");
const TimeNs kEnd = *parse_iso8601("2013-02-02T01:00:00Z");

struct Archive {
  TempDir& dir;
  Config config = shipped_config();
  fs::path config_path, raw, ref;
  explicit Archive(TempDir& d) : dir(d) {
    config.station.name = "TEST-1";
    config.station.activity.k9_nt = 500;  // the K index on
    config.station.activity.longitude_deg = 355.65;
    config_path = dir / "station.toml";
    write_all(config_path, to_toml(config));
    raw = dir / "raw";
    ref = dir / "ref";
    std::string error;
    auto journal = RawJournal::open(raw.string(), "TEST-1", error);
    EXPECT_TRUE(journal) << error;
    Simulator sim(config.instrument, config.simulator);
    test::journal_simulated_frames(*journal, sim, config.simulator.field, kFirst, kEnd);
    fs::create_directories(ref);
    for (std::int64_t day = floor_div(kFirst, kNsPerDay); day <= floor_div(kEnd, kNsPerDay); ++day) {
      const std::string date = format_iso8601(day * kNsPerDay).substr(0, 10);
      const std::string name = "spt" + date.substr(0, 4) + date.substr(5, 2) + date.substr(8, 2) + "vmin.min";
      write_all(ref / name, synthetic_iaga(config.simulator.field, "SPT", day, 1, INT64_MAX));
    }
  }
  std::string args(const fs::path& db, const fs::path& reports, const std::string& more = "",
                   const fs::path& journal = {}, const fs::path& reference = {}) const {
    return "reprocess --config '" + config_path.string() + "' --journal '" +
           (journal.empty() ? raw : journal).string() + "' --reference '" +
           (reference.empty() ? ref : reference).string() + "' --db '" + db.string() + "' --report-dir '" +
           reports.string() + "' " + more;
  }
};

std::string dump(const fs::path& db, const TempDir& dir) {
  const RunResult r = run_moura("store dump '" + db.string() + "'", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return r.out;
}

// The whole journal in one pass, and month by month in two processes: the same store and reports.
TEST(Reprocess, MonthsInSeparateProcessesEqualOnePassByteForByte) {
  TempDir dir;
  Archive a(dir);
  const RunResult one = run_moura(a.args(dir / "one.sqlite", dir / "one-reports"), dir);
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_NE(one.out.find("reprocessed TEST-1"), std::string::npos) << one.out;
  const RunResult m1 =
      run_moura(a.args(dir / "months.sqlite", dir / "months-reports", "--month 2013-01"), dir);
  ASSERT_EQ(m1.exit_code, 0) << m1.err;
  // After month 1 alone the stores differ (the comparison can fail).
  const RunResult partial = run_moura(
      "store compare '" + (dir / "one.sqlite").string() + "' '" + (dir / "months.sqlite").string() + "'",
      dir);
  EXPECT_EQ(partial.exit_code, 1) << partial.out << partial.err;
  EXPECT_NE(partial.out.find("differ: table "), std::string::npos) << partial.out;
  const RunResult m2 =
      run_moura(a.args(dir / "months.sqlite", dir / "months-reports", "--month 2013-02"), dir);
  ASSERT_EQ(m2.exit_code, 0) << m2.err;
  EXPECT_NE(m2.err.find("checkpoint: restored"), std::string::npos) << m2.err;
  const RunResult same = run_moura(
      "store compare '" + (dir / "one.sqlite").string() + "' '" + (dir / "months.sqlite").string() +
          "' --reports '" + (dir / "one-reports").string() + "' '" + (dir / "months-reports").string() + "'",
      dir);
  EXPECT_EQ(same.exit_code, 0) << same.out << same.err;
  EXPECT_NE(same.out.find("equal: 12 tables"), std::string::npos) << same.out;

  // What was made is the service's whole output, not an empty store equal to another.
  auto s = open_store(dir / "one.sqlite");
  const TimeNs day = 86400 * kNsPerSecond;
  EXPECT_GT(s->minutes("TEST-1", kFirst, kEnd).size(), 2000u);
  const auto comparisons = s->comparisons("TEST-1", kFirst, kEnd);
  EXPECT_GT(comparisons.size(), 2000u);
  EXPECT_TRUE(std::isfinite(comparisons[100].reference[0]));  // matched with the files' minutes
  EXPECT_GT(s->estimates("TEST-1", kFirst, kEnd).size(), 6u);
  EXPECT_GT(s->reference_minutes("SPT", kFirst - day, kEnd + day).size(), 2000u);
  EXPECT_FALSE(s->kindex("TEST-1", kFirst, kEnd).empty());
  EXPECT_TRUE(s->state("checkpoint.comparison").has_value());
  EXPECT_FALSE(s->suppressions("TEST-1", INT64_MIN / kNsPerDay, INT64_MAX / kNsPerDay).empty());
  EXPECT_EQ(s->state("report.last_day"), std::to_string(floor_div(kFirst, kNsPerDay) + 1));
  for (const char* d : {"2013-01-31", "2013-02-01"})
    EXPECT_TRUE(fs::exists(dir / "one-reports" / d / "report.html")) << d;
  EXPECT_FALSE(fs::exists(dir / "one-reports" / "2013-02-02"));
}

// A month again is a no-op that leaves the store as it was; a month before its predecessor is refused.
TEST(Reprocess, AMonthTwiceIsANoOpAndOutOfOrderIsRefused) {
  TempDir dir;
  Archive a(dir);
  const RunResult early = run_moura(a.args(dir / "s.sqlite", dir / "r", "--month 2013-02"), dir);
  EXPECT_EQ(early.exit_code, 2) << early.out << early.err;
  EXPECT_NE(early.err.find("2013-01 must be reprocessed first"), std::string::npos) << early.err;
  ASSERT_EQ(run_moura(a.args(dir / "s.sqlite", dir / "r", "--month 2013-01"), dir).exit_code, 0);
  const std::string before = dump(dir / "s.sqlite", dir);
  const RunResult again = run_moura(a.args(dir / "s.sqlite", dir / "r", "--month 2013-01"), dir);
  EXPECT_EQ(again.exit_code, 0) << again.err;
  EXPECT_NE(again.out.find("nothing to do: 2013-01 was reprocessed already"), std::string::npos) << again.out;
  EXPECT_EQ(dump(dir / "s.sqlite", dir), before);
  // A store of another calibration is not mixed with this one.
  Config other = a.config;
  other.instrument.sensor[0].axis[0].offset_drift_per_c += 0.01;
  write_all(dir / "other.toml", to_toml(other));
  const RunResult mixed = run_moura("reprocess --config '" + (dir / "other.toml").string() + "' --journal '" +
                                        a.raw.string() + "' --reference '" + a.ref.string() + "' --db '" +
                                        (dir / "s.sqlite").string() + "' --no-reports",
                                    dir);
  EXPECT_EQ(mixed.exit_code, 2) << mixed.err;
  EXPECT_NE(mixed.err.find("reprocess into a new store"), std::string::npos) << mixed.err;
  EXPECT_EQ(dump(dir / "s.sqlite", dir), before);
}

// Bad input: a damaged journal line is dropped and counted as the live service does, and named with its
// file and line; a day without its reference file leaves that day's minutes unmatched; a damaged
// reference file stops the run with a located error, the store keeps its last checkpoint, and the run
// after the fix gives the clean pass's store exactly.
TEST(Reprocess, BadInputIsLocatedAndNothingStoredIsLost) {
  TempDir dir;
  Archive a(dir);
  // The clean month 1 and, of the same journal with one line damaged, its run.
  const fs::path damaged = dir / "raw-damaged";
  fs::copy(a.raw, damaged);
  const fs::path jan = damaged / "TEST-1-2013-01-31.csv";
  std::string text = read_all(jan);
  std::size_t at = 0;
  for (int k = 0; k < 1000; ++k)
    at = text.find('\n', at) + 1;
  text[text.find(',', at) + 2] = 'Z';  // line 1001 (after the header's line), its second field
  write_all(jan, text);
  const RunResult clean = run_moura(a.args(dir / "clean.sqlite", dir / "rc", "--through 2013-01"), dir);
  ASSERT_EQ(clean.exit_code, 0) << clean.err;
  const RunResult bad = run_moura(a.args(dir / "bad.sqlite", dir / "rb", "--through 2013-01", damaged), dir);
  EXPECT_EQ(bad.exit_code, 0) << bad.err;
  EXPECT_NE(bad.err.find("TEST-1-2013-01-31.csv:1001: not a frame"), std::string::npos) << bad.err;
  // One more malformed line than the clean journal, and one more frame missing from the sequence after it.
  const auto count = [&](const fs::path& db, const std::string& reason) {
    std::int64_t n = 0;
    for (const auto& [axis, why, c] :
         open_store(db)->suppressions("TEST-1", INT64_MIN / kNsPerDay, INT64_MAX / kNsPerDay))
      if (axis == "frame" && why == reason) n += c;
    return n;
  };
  EXPECT_EQ(count(dir / "bad.sqlite", "malformed"), count(dir / "clean.sqlite", "malformed") + 1);
  EXPECT_EQ(count(dir / "bad.sqlite", "frames_missing"), count(dir / "clean.sqlite", "frames_missing") + 1);

  // Without 2013-02-01's reference file: a warning naming the day, its minutes unmatched.
  const fs::path partial = dir / "ref-partial";
  fs::copy(a.ref, partial);
  fs::remove(partial / "spt20130201vmin.min");
  const RunResult gap = run_moura(a.args(dir / "gap.sqlite", dir / "rg", "", {}, partial), dir);
  EXPECT_EQ(gap.exit_code, 0) << gap.err;
  EXPECT_NE(gap.err.find("no day file of 2013-02-01"), std::string::npos) << gap.err;
  EXPECT_NE(gap.out.find("1 day(s) without one"), std::string::npos) << gap.out;
  // Its minutes are there, its reference minutes not; MOURA's minutes of that day waited the horizon (24 h)
  // for them: those of its first hour went unmatched by the data's end, the rest still wait.
  const TimeNs feb1 = *parse_iso8601("2013-02-01T00:00:00Z");
  auto g = open_store(dir / "gap.sqlite");
  EXPECT_GT(g->minutes("TEST-1", feb1, feb1 + 86400 * kNsPerSecond).size(), 1400u);
  EXPECT_TRUE(g->reference_minutes("SPT", feb1, feb1 + 86400 * kNsPerSecond).empty());
  EXPECT_GT(g->reference_minutes("SPT", feb1 + 86400 * kNsPerSecond, kEnd).size(), 50u);
  const auto unmatched = g->comparisons("TEST-1", feb1, feb1 + 86400 * kNsPerSecond);
  ASSERT_GT(unmatched.size(), 40u);
  EXPECT_LT(unmatched.size(), 70u);
  for (const ComparisonRow& c : unmatched)
    EXPECT_TRUE(std::isnan(c.reference[0]));

  // A damaged reference file: located, stopped; fixed, taken up again: the clean pass's store.
  const fs::path broken = dir / "ref-broken";
  fs::copy(a.ref, broken);
  const fs::path feb = broken / "spt20130201vmin.min";
  std::string iaga = read_all(feb);
  const std::size_t rec = iaga.find("2013-02-01 00:10:00.000");
  ASSERT_NE(rec, std::string::npos);
  iaga.replace(rec + 30, 6, "1x3.45");
  write_all(feb, iaga);
  const RunResult stop = run_moura(a.args(dir / "fixed.sqlite", dir / "rf", "", {}, broken), dir);
  EXPECT_EQ(stop.exit_code, 2) << stop.err;
  EXPECT_NE(stop.err.find("spt20130201vmin.min:"), std::string::npos) << stop.err;
  EXPECT_NE(stop.err.find("stopped, the store keeps its last checkpoint"), std::string::npos) << stop.err;
  fs::copy_file(a.ref / "spt20130201vmin.min", feb, fs::copy_options::overwrite_existing);
  const RunResult after = run_moura(a.args(dir / "fixed.sqlite", dir / "rf", "", {}, broken), dir);
  ASSERT_EQ(after.exit_code, 0) << after.err;
  const RunResult whole = run_moura(a.args(dir / "whole.sqlite", dir / "rw"), dir);
  ASSERT_EQ(whole.exit_code, 0) << whole.err;
  const RunResult same = run_moura("store compare '" + (dir / "whole.sqlite").string() + "' '" +
                                       (dir / "fixed.sqlite").string() + "' --reports '" +
                                       (dir / "rw").string() + "' '" + (dir / "rf").string() + "'",
                                   dir);
  EXPECT_EQ(same.exit_code, 0) << same.out << same.err;
}

}  // namespace
}  // namespace moura
