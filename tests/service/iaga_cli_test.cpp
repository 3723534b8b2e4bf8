// `moura iaga ...` as an operator runs it: exit codes, located errors, values to the last digit.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "support/iaga_minutes.hpp"
#include "test_support.hpp"

namespace moura::test {
namespace {

std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);)
    out.push_back(l);
  return out;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

std::vector<std::string> words(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string w; in >> w;)
    out.push_back(w);
  return out;
}

TEST(MouraCli, VersionHelpAndUsageExitCodes) {
  TempDir dir;
  RunResult r = run_moura("--version", dir);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("moura "), std::string::npos);
  EXPECT_EQ(run_moura("iaga dump --help", dir).exit_code, 0);
  EXPECT_EQ(run_moura("", dir).exit_code, 2);
  EXPECT_EQ(run_moura("iaga dump --frame polar x.min", dir).exit_code, 2);
  r = run_moura("iaga dump /nonexistent/file.min", dir);
  EXPECT_EQ(r.exit_code, 2);
}

TEST(MouraCli, DumpXyzGivesTheFileValuesToTheLastDigit) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  const auto path = iaga_data("esk20031030dmin.min");
  const RunResult r = run_moura("iaga dump --frame xyz --format csv '" + path.string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto out = lines_of(r.out);
  ASSERT_EQ(out.size(), 1441u);
  EXPECT_EQ(out[0], "time,X,Y,Z,F");
  // Independently of the reader: the file's own text, record by record.
  std::vector<std::vector<std::string>> file_records;
  for (const auto& l : lines_of(read_all(path)))
    if (!l.empty() && l[0] == '2') file_records.push_back(words(l));
  ASSERT_EQ(file_records.size(), 1440u);
  for (std::size_t i = 0; i < file_records.size(); ++i) {
    const auto& w = file_records[i];
    const auto f = split(out[i + 1], ',');
    ASSERT_EQ(f.size(), 5u);
    EXPECT_EQ(f[0], w[0] + "T" + w[1].substr(0, 8) + "Z");
    for (int k = 0; k < 4; ++k)
      EXPECT_EQ(f[static_cast<std::size_t>(k + 1)], w[static_cast<std::size_t>(k + 3)]) << out[i + 1];
  }
}

TEST(MouraCli, DumpJoinsFilesInTimeOrderAndConvertsHdz) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  RunResult r = run_moura("iaga dump --frame xyz '" + iaga_data("esk20031031dmin.min").string() + "' '" +
                              iaga_data("esk20031029dmin.min").string() + "'",
                          dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto out = lines_of(r.out);
  ASSERT_EQ(out.size(), 2881u);
  EXPECT_EQ(out[1].substr(0, 20), "2003-10-29T00:00:00Z");
  EXPECT_EQ(out[2880].substr(0, 20), "2003-10-31T23:59:00Z");

  // Boulder variation hdZ with DECBAS 5527: hand-computed X = 20614.27, Y = 3281.64 for the first minute.
  r = run_moura("iaga dump --frame xyz '" + iaga_data("bou20141101vmin.min").string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  out = lines_of(r.out);
  EXPECT_EQ(out[1], "2014-11-01T00:00:00Z,20614.27,3281.64,47477.30,52397.33");
  // Native: the file's elements as they are.
  r = run_moura("iaga dump --format json '" + iaga_data("bou20141101vmin.min").string() + "'", dir);
  out = lines_of(r.out);
  const auto j = nlohmann::json::parse(out[0]);
  EXPECT_EQ(j["time"], "2014-11-01T00:00:00Z");
  EXPECT_DOUBLE_EQ(j["H"].get<double>(), 20873.75);
  EXPECT_DOUBLE_EQ(j["D"].get<double>(), -9.99);
}

TEST(MouraCli, MissingValuesAreEmptyOrNull) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  RunResult r = run_moura("iaga dump --format json '" + iaga_data("LLO20200106vmin.min").string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(lines_of(r.out)[0]);
  EXPECT_TRUE(j["NUL"].is_null());
  EXPECT_DOUBLE_EQ(j["U"].get<double>(), 8330.22);
  r = run_moura("iaga dump '" + iaga_data("LLO20200106vmin.min").string() + "'", dir);
  EXPECT_EQ(lines_of(r.out)[1], "2020-01-06T00:00:00Z,8330.22,-18968.30,39293.03,");
  // UVW has no X Y Z: refused with a reason.
  r = run_moura("iaga dump --frame xyz '" + iaga_data("LLO20200106vmin.min").string() + "'", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cannot be converted"), std::string::npos);
}

TEST(MouraCli, BrokenFileGivesExit2AndALocatedMessage) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  std::string text = read_all(iaga_data("esk20031029dmin.min"));
  // Line 30 is the fourth record; break its Y value.
  const std::size_t at = text.find("2003-10-29 00:03:00.000");
  ASSERT_NE(at, std::string::npos);
  text[at + 44] = 'x';
  write_all(dir / "broken.min", text);
  RunResult r = run_moura("iaga dump --frame xyz '" + (dir / "broken.min").string() + "'", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("broken.min:30:43: ESKY: "), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << "nothing is printed from a file that did not parse";

  r = run_moura("iaga dump --skip-bad '" + (dir / "broken.min").string() + "'", dir);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.err.find("skipped " + (dir / "broken.min").string() + ":30:43"), std::string::npos) << r.err;
  const auto out = lines_of(r.out);
  EXPECT_EQ(out.size(), 1440u);  // header + 1439 records
  EXPECT_EQ(r.out.find("2003-10-29T00:03:00Z"), std::string::npos);

  write_all(dir / "page.min", "<html><body>502 Bad Gateway</body></html>\n");
  r = run_moura("iaga info '" + (dir / "page.min").string() + "'", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("page.min:1:1: "), std::string::npos) << r.err;
}

TEST(MouraCli, InfoReportsTheMetadata) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  const RunResult r = run_moura("iaga info '" + iaga_data("bou20141101vmin.min").string() + "' '" +
                                    iaga_data("LLO20200106vsec.sec").string() + "'",
                                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto out = lines_of(r.out);
  ASSERT_EQ(out.size(), 2u);
  const auto bou = nlohmann::json::parse(out[0]);
  EXPECT_EQ(bou["iaga_code"], "BOU");
  EXPECT_EQ(bou["station"], "Boulder");
  EXPECT_DOUBLE_EQ(bou["latitude"].get<double>(), 40.137);
  EXPECT_DOUBLE_EQ(bou["longitude"].get<double>(), 254.764);
  EXPECT_DOUBLE_EQ(bou["elevation"].get<double>(), 1682);
  EXPECT_EQ(bou["reported"], "HDZF");
  EXPECT_EQ(bou["data_type"], "variation");
  EXPECT_DOUBLE_EQ(bou["interval_s"].get<double>(), 60);
  EXPECT_EQ(bou["first"], "2014-11-01T00:00:00Z");
  EXPECT_EQ(bou["last"], "2014-11-01T23:59:00Z");
  EXPECT_EQ(bou["records"], 1440);
  EXPECT_EQ(bou["missing"]["H"], 0);
  EXPECT_EQ(bou["line_ending"], "crlf");
  const auto llo = nlohmann::json::parse(out[1]);
  EXPECT_DOUBLE_EQ(llo["interval_s"].get<double>(), 1);
  EXPECT_EQ(llo["records"], 14401);
  EXPECT_EQ(llo["missing"]["NUL"], 14401);
  EXPECT_TRUE(llo["latitude"].is_null());
}

// IAGA-2002 is ASCII, but a header in Latin-1 is met (an accented station name): info reports the file,
// its JSON still valid, the byte that is not UTF-8 shown as U+FFFD. It aborted with an uncaught
// nlohmann exception (exit 134) before.
TEST(MouraCli, InfoOfAHeaderInLatin1IsValidJson) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  std::string text = read_all(iaga_data("bou20141101vmin.min"));
  const std::size_t at = text.find("Boulder");
  ASSERT_NE(at, std::string::npos);
  text[at + 1] = '\xf6';  // "B\xf6ulder": o with diaeresis in Latin-1, not UTF-8
  write_all(dir / "latin1.min", text);
  const RunResult r = run_moura("iaga info '" + (dir / "latin1.min").string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto info = nlohmann::json::parse(r.out);
  EXPECT_EQ(info["station"], "B\xef\xbf\xbdulder");
  EXPECT_EQ(info["records"], 1440);
}

TEST(MouraCli, ConvertWritesBackIdenticalAndToXyz) {
  MOURA_REQUIRE_SHARED();
  TempDir dir;
  const auto bou = iaga_data("bou20141101vmin.min");
  RunResult r =
      run_moura("iaga convert '" + bou.string() + "' --out '" + (dir / "same.min").string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(read_all(dir / "same.min"), read_all(bou));
  r = run_moura("iaga convert '" + bou.string() + "' --frame xyz --line-ending lf --out '" +
                    (dir / "xyz.min").string() + "'",
                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string xyz = read_all(dir / "xyz.min");
  EXPECT_EQ(xyz.find('\r'), std::string::npos);
  EXPECT_NE(xyz.find("BOUX      BOUY      BOUZ      BOUF   |"), std::string::npos);
  EXPECT_EQ(xyz.find("DECBAS"), std::string::npos) << "the baseline no longer applies to X Y Z";
  for (const auto& l : lines_of(xyz))
    EXPECT_EQ(l.size(), 70u) << l;
  // Read back: the same X Y Z as converting the original.
  const RunResult a = run_moura("iaga dump --frame xyz '" + bou.string() + "'", dir);
  const RunResult b = run_moura("iaga dump --frame xyz '" + (dir / "xyz.min").string() + "'", dir);
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(a.out, b.out);
}

// A year in one file is read in parts on every core and dump streams clean files from their text
// (docs/benchmarks.md, issue 17): the same output as the general path, which dump takes when a file has no
// records (here a header alone, which adds nothing to the output), and the same located errors.
TEST(MouraCli, LargeFilesAndDayFilesGiveWhatTheGeneralPathGives) {
  TempDir dir;
  const std::string header = xyzf_minutes_header("test");
  std::string year = header;
  std::vector<std::string> days;
  const TimeNs t0 = *parse_iso8601("2013-01-01T00:00:00Z");
  const int n_days = 120;  // 12 MB: three parts of 4 MiB
  std::size_t gaps = 0;
  for (int d = 0; d < n_days; ++d) {
    std::string day = header;
    for (int m = 0; m < 1440; ++m) {
      const int i = d * 1440 + m;
      const TimeNs t = t0 + static_cast<TimeNs>(i) * 60 * kNsPerSecond;
      std::string rec;
      append_xyzf_minute(rec, t, 27000.0 + std::sin(i * 1e-3) * 300.0, -1200.0 + (i % 977) * 0.37,
                         -0.004 * (i % 7));
      if (i % 10007 == 3) {
        rec.replace(30, 10, "  99999.00");  // a gap in X
        ++gaps;
      }
      if (i % 50021 == 11) rec.replace(30, 10, " 000027.25");  // leading zeros: read, written as 27.25
      if (i % 70001 == 5) rec.insert(30, " ");                 // not the fixed columns: the reader's path
      day += rec;
    }
    year += day.substr(header.size());
    days.push_back((dir / fmt::format("spt2013{:03d}.min", d + 1)).string());
    write_all(days.back(), day);
  }
  const std::string big = (dir / "year.min").string(), alone = (dir / "alone.min").string();
  write_all(big, year);
  write_all(alone, header);
  std::string day_args;
  for (const std::string& d : days)
    day_args += " '" + d + "'";
  for (const std::string& format : {std::string("csv"), std::string("json")}) {
    for (const std::string& files : {"'" + big + "'", day_args}) {
      const RunResult fast = run_moura("iaga dump --format " + format + " " + files, dir);
      const RunResult general =
          run_moura("iaga dump --format " + format + " " + files + " '" + alone + "'", dir);
      ASSERT_EQ(fast.exit_code, 0) << fast.err;
      ASSERT_EQ(general.exit_code, 0) << general.err;
      EXPECT_EQ(fast.err, general.err);
      EXPECT_EQ(lines_of(fast.out).size(), static_cast<std::size_t>(n_days) * 1440 + (format == "csv"));
      EXPECT_TRUE(fast.out == general.out) << format << " " << files.substr(0, 60);
    }
  }
  const RunResult csv = run_moura("iaga dump '" + big + "'", dir);
  EXPECT_NE(csv.out.find(",27.25,"), std::string::npos);
  const RunResult info = run_moura("iaga info '" + big + "'", dir);
  ASSERT_EQ(info.exit_code, 0) << info.err;
  const auto j = nlohmann::json::parse(info.out);
  EXPECT_EQ(j["records"], n_days * 1440);
  EXPECT_EQ(j["first"], "2013-01-01T00:00:00Z");
  EXPECT_EQ(j["last"], "2013-04-30T23:59:00Z");
  EXPECT_EQ(j["interval_s"], 60.0);
  EXPECT_EQ(j["missing"]["X"], gaps);
  // A bad value deep in a part: the reader's located error, for info and dump alike.
  std::string damaged = year;
  std::size_t pos = damaged.size() * 7 / 8;
  pos = damaged.find('\n', pos) + 1;
  const std::size_t line_no =
      static_cast<std::size_t>(std::count(damaged.begin(), damaged.begin() + pos, '\n')) + 1;
  damaged[pos + 35] = 'x';
  write_all(big, damaged);
  for (const char* what : {"info", "dump"}) {
    const RunResult r = run_moura(std::string("iaga ") + what + " '" + big + "'", dir);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(r.out, "");
    EXPECT_NE(r.err.find(big + ":" + std::to_string(line_no) + ":"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("is not a number"), std::string::npos) << r.err;
  }
}

}  // namespace
}  // namespace moura::test
