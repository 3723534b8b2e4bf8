// `moura iaga dump`'s line from a conformant record's text (RecordText) against the line formatted from the
// Record the reader makes of it, as dump's general path does: seeded lines of every kind of value.
#include "service/cli/iaga_dump_text.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "core/number_text.hpp"
#include "core/time.hpp"
#include "intermagnet/iaga2002.hpp"

namespace moura::cli {
namespace {

const std::string kHead =
    " Format                 IAGA-2002                                    |\n"
    " IAGA CODE              SPT                                          |\n"
    " Reported               XYZF                                         |\n"
    "DATE       TIME         DOY     SPTX      SPTY      SPTZ      SPTF   |\n";

// What dump's general path writes of the record (DumpFormat, native elements, two decimals).
std::string formatted(const iaga::Record& r, bool json) {
  static const char* kNames[] = {"X", "Y", "Z", "F"};
  std::string out;
  if (json) out += "{\"time\":\"";
  append_iso8601(out, r.time);
  if (json) out += '"';
  for (std::size_t k = 0; k < 4; ++k) {
    out += json ? fmt::format(",\"{}\":", kNames[k]) : std::string(",");
    if (std::isfinite(r.value[k]))
      append_fixed_as_fmt(out, r.value[k], 2);
    else if (json)
      out += "null";
  }
  out += json ? "}\n" : "\n";
  return out;
}

// A value field of ten characters as writers produce them, and a few as they should not.
std::string field(std::mt19937_64& rng) {
  switch (rng() % 12) {
    case 0:
      return "  99999.00";
    case 1:
      return "  88888.00";
    case 2:
      return "  99999.90";
    case 3:
      return "  88888.80";
    case 4:
      return "     -0.00";
    case 5:
      return fmt::format("{:>10}", fmt::format("{}{:0{}}.{:02}", rng() % 2 ? "-" : "", rng() % 1000,
                                               1 + rng() % 6, rng() % 100));  // leading zeros
    case 6:
      return fmt::format("{:>10}", fmt::format("{}.{:02}", 99990 + rng() % 20, rng() % 100));  // near them
    default: {
      const double v = static_cast<double>(static_cast<std::int64_t>(rng() % 200000000) - 100000000) / 100.0;
      return fmt::format("{:>10.2f}", v / std::pow(10.0, static_cast<double>(rng() % 6)));
    }
  }
}

TEST(IagaDumpText, ConformantLinesGiveTheTextOfTheirRecords) {
  std::mt19937_64 rng(17);
  RecordText csv, json;
  json.json = true;
  json.keys = {",\"X\":", ",\"Y\":", ",\"Z\":", ",\"F\":"};
  std::size_t compared = 0;
  for (int i = 0; i < 200000; ++i) {
    const int doy = 1 + static_cast<int>(rng() % 365);
    const TimeNs day = days_from_civil({2013, 1, 1}).value() + doy - 1;
    const CivilDate d = civil_from_days(day);
    std::string line =
        fmt::format("{:04}-{:02}-{:02} {:02}:{:02}:{:02}.{:03} {:03}   ", d.year, d.month, d.day, rng() % 24,
                    rng() % 60, rng() % 60, rng() % 4 ? 0 : rng() % 1000, doy);
    for (int k = 0; k < 4; ++k)
      line += field(rng);
    if (rng() % 8 == 0) line[rng() % line.size()] = " -.:+x0|9"[rng() % 9];  // damage one character
    if (rng() % 50 == 0) line.insert(rng() % line.size(), 1, ' ');
    iaga::Record r;
    std::size_t n = 0;
    iaga::Sink sink;
    sink.on_records = [&](std::span<const iaga::Record> b) {
      n += b.size();
      if (!b.empty()) r = b.front();
    };
    // Only lines the reader took are given to it (dump reads every file first).
    if (!iaga::parse_text(kHead + line + "\n", "t.min", sink) || n != 1) continue;
    for (const RecordText* rt : {&csv, &json}) {
      std::vector<char> out(rt->room() + 64, '#');
      char* end = rt->line(line, out.data());
      if (!end) continue;
      ++compared;
      EXPECT_EQ(std::string(out.data(), end), formatted(r, rt->json)) << line;
    }
  }
  // Most lines are conformant: the comparison is not empty.
  EXPECT_GT(compared, 200000u);
}

#if defined(__SSE2__)
// The SSE2 checks against the word-at-a-time ones on every line, whether the reader takes it or not: the
// same lines taken, the same starts and gaps.
TEST(IagaDumpText, TheSse2ChecksAgreeWithTheWordChecks) {
  std::mt19937_64 rng(2017);
  std::size_t taken = 0, refused = 0;
  for (int i = 0; i < 300000; ++i) {
    std::string line =
        fmt::format("2013-{:02}-{:02} {:02}:{:02}:{:02}.{:03} {:03}   ", 1 + rng() % 12, 1 + rng() % 31,
                    rng() % 26, rng() % 62, rng() % 62, rng() % 4 ? 0 : rng() % 1000, rng() % 400);
    for (int k = 0; k < 4; ++k)
      line += field(rng);
    const int damage = static_cast<int>(rng() % 4);  // none, or up to three characters anywhere
    for (int d = 0; d < damage; ++d)
      line[rng() % line.size()] = " -.:+x0|98\t"[rng() % 11];
    if (line.size() != 70) continue;
    // A line at the end of a buffer: nothing past its 70 characters is read.
    std::vector<char> at_end(line.begin(), line.end());
    std::array<int, 4> s1{}, s2{};
    std::array<bool, 4> g1{}, g2{};
    const bool w = RecordText::check_words(at_end.data(), s1, g1);
    const bool x = RecordText::check_sse2(at_end.data(), s2, g2);
    ASSERT_EQ(w, x) << line;
    if (!w) {
      ++refused;
      continue;
    }
    ++taken;
    EXPECT_EQ(s1, s2) << line;
    EXPECT_EQ(g1, g2) << line;
  }
  EXPECT_GT(taken, 50000u);
  EXPECT_GT(refused, 50000u);
}
#endif

TEST(IagaDumpText, LinesThatAreNotConformantAreLeftToTheReader) {
  RecordText rt;
  char out[256];
  const std::string good = "2013-01-01 00:00:00.000 001         1.00      2.00      3.00      4.00";
  ASSERT_NE(rt.line(good, out), nullptr);
  EXPECT_EQ(std::string(out + 0, rt.line(good, out)), "2013-01-01T00:00:00Z,1.00,2.00,3.00,4.00\n");
  for (const std::string& bad : {
           std::string("2013-01-01 24:00:00.000 001         1.00      2.00      3.00      4.00"),  // 24:00
           std::string("2013-01-01 00:00:00.000 001         1.00      2.00      3.00      4.0 "),
           std::string("2013-01-01 00:00:00.000 001         1.00      2.00      3.00     4.000"),
           std::string("2013-01-01 00:00:00.000 001        +1.00      2.00      3.00      4.00"),
           std::string("2013-01-01 00:00:00.000 001       - 1.00      2.00      3.00      4.00"),
           std::string("2013-01-01 00:00:00.000 001         1.00      2.00      3.00      4.00 "),
           std::string("2013-01-01T00:00:00.000 001         1.00      2.00      3.00      4.00"),
           std::string("2013-01-01 00:00:00.000 001          .00      2.00      3.00      4.00"),
       })
    EXPECT_EQ(rt.line(bad, out), nullptr) << bad;
}

}  // namespace
}  // namespace moura::cli
