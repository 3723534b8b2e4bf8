// The IAGA-2002 layer: reading every case of the format and of real files, frames, writing back.
#include "intermagnet/iaga2002.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "intermagnet/frame.hpp"
#include "test_support.hpp"

namespace moura::iaga {
namespace {

std::string hline(const std::string& label, const std::string& value) {
  return fmt::format(" {:<23}{:<45}|\n", label, value);
}

std::string standard_header(const std::string& code, const std::string& reported, const std::string& type,
                            const std::string& interval = "Filtered 1-minute (00:15-01:45)") {
  return hline("Format", "IAGA-2002") + hline("Source of Data", "Test Institute") +
         hline("Station Name", "Testville") + hline("IAGA CODE", code) +
         hline("Geodetic Latitude", "39.547") + hline("Geodetic Longitude", "355.651") +
         hline("Elevation", "922") + hline("Reported", reported) + hline("Sensor Orientation", "HDZF") +
         hline("Digital Sampling", "0.1 second") + hline("Data Interval Type", interval) +
         hline("Data Type", type);
}

std::string column_line(const std::string& code, const std::string& e) {
  // e: four element names
  std::array<std::string, 4> el{std::string(1, e[0]), std::string(1, e[1]), std::string(1, e[2]),
                                std::string(1, e[3])};
  return standard_column_line(code, el, 4) + "\n";
}

std::string rec(const std::string& date, const std::string& time, int doy, double a, double b, double c,
                double d) {
  return fmt::format("{} {} {:03d}   {:>10.2f}{:>10.2f}{:>10.2f}{:>10.2f}\n", date, time, doy, a, b, c, d);
}

struct Parsed {
  ReadResult result;
  File file;
};

Parsed parse(const std::string& text, ReadOptions options = {}) {
  Parsed p;
  p.file.path = "test.min";
  Sink sink;
  sink.on_header = [&](const Header& h) { p.file.header = h; };
  sink.on_records = [&](std::span<const Record> b) {
    p.file.records.insert(p.file.records.end(), b.begin(), b.end());
  };
  p.result = parse_text(text, "test.min", sink, options);
  p.file.header.final_newline = p.result.final_newline;
  return p;
}

TimeNs at(const char* iso) {
  return *parse_iso8601(iso);
}

TEST(Iaga2002Reader, AHeaderNumberHasOneSignAtMost) {
  for (const auto& [elevation, expected] : {std::pair<std::string, std::optional<double>>{"+922", 922.0},
                                            {"-12.5", -12.5},
                                            {"+-922", std::nullopt},
                                            {"++922", std::nullopt},
                                            {"+", std::nullopt}}) {
    std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF") +
                       rec("2013-02-21", "00:00:00.000", 52, 26123.4, -1089.5, 34981.2, 43672.1);
    const std::string from = hline("Elevation", "922");
    text.replace(text.find(from), from.size(), hline("Elevation", elevation));
    const Parsed p = parse(text);
    ASSERT_TRUE(p.result) << p.result.error->to_string();
    EXPECT_EQ(p.file.header.number_field("Elevation"), expected) << elevation;
  }
}

TEST(Iaga2002Reader, ReadsHeadersCommentsColumnsAndRecords) {
  const std::string text =
      standard_header("SPT", "XYZF", "Definitive") + hline("Publication Date", "2014-01-01") +
      " # This is a comment about the data                                  |\n" +
      column_line("SPT", "XYZF") + rec("2013-02-21", "00:00:00.000", 52, 26123.4, -1089.5, 34981.2, 43672.1) +
      rec("2013-02-21", "00:01:00.000", 52, 26123.5, -1089.6, 34981.3, 43672.2);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  const Header& h = p.file.header;
  EXPECT_EQ(h.iaga_code(), "SPT");
  EXPECT_EQ(h.field("station name"), "Testville");
  EXPECT_EQ(h.field("Publication Date"), "2014-01-01");
  EXPECT_DOUBLE_EQ(*h.number_field("Geodetic Latitude"), 39.547);
  EXPECT_DOUBLE_EQ(*h.number_field("Elevation"), 922);
  EXPECT_EQ(h.reported(), "XYZF");
  EXPECT_EQ(h.data_type(), DataType::definitive);
  EXPECT_DOUBLE_EQ(*h.interval_s(), 60.0);
  ASSERT_EQ(p.file.records.size(), 2u);
  EXPECT_EQ(p.file.records[0].time, at("2013-02-21T00:00:00Z"));
  EXPECT_DOUBLE_EQ(p.file.records[1].value[0], 26123.5);
  EXPECT_DOUBLE_EQ(p.file.records[1].value[1], -1089.6);
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 60.0);
  int comments = 0;
  for (const auto& l : h.lines)
    comments += l.kind == HeaderLine::Kind::comment;
  EXPECT_EQ(comments, 1);
}

TEST(Iaga2002Reader, MissingAndNotRecordedSentinelsInBothAccuracies) {
  const std::string text = standard_header("SPT", "XYZF", "Variation") + column_line("SPT", "XYZF") +
                           rec("2013-02-21", "00:00:00.000", 52, 99999.00, 88888.00, 99999.90, 88888.80) +
                           rec("2013-02-21", "00:01:00.000", 52, 1.0, 2.0, 3.0, 88888.00);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result);
  const Record& r = p.file.records[0];
  EXPECT_EQ(r.gap[0], Gap::missing);
  EXPECT_EQ(r.gap[1], Gap::not_recorded);
  EXPECT_EQ(r.gap[2], Gap::missing_tenths);
  EXPECT_EQ(r.gap[3], Gap::not_recorded_tenths);
  for (double v : r.value)
    EXPECT_TRUE(std::isnan(v));
  EXPECT_EQ(p.file.records[1].gap[0], Gap::present);
  // Written back as read.
  EXPECT_EQ(write_text(p.file.header, p.file.records), text);
}

TEST(Iaga2002Reader, CrlfNoFinalNewlineTrailingBlankLinesAnyCaseLabels) {
  std::string text = standard_header("SPT", "XYZF", "variation") + column_line("SPT", "XYZF") +
                     rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4) +
                     rec("2013-02-21", "00:01:00.000", 52, 1, 2, 3, 4);
  // CRLF line ends.
  std::string crlf;
  for (char c : text)
    crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  Parsed p = parse(crlf);
  ASSERT_TRUE(p.result);
  EXPECT_EQ(p.file.header.line_ending, LineEnding::crlf);
  EXPECT_EQ(write_text(p.file.header, p.file.records), crlf);
  WriteOptions lf;
  lf.line_ending = LineEnding::lf;
  EXPECT_EQ(write_text(p.file.header, p.file.records, lf), text);

  // No final newline: read, and written back the same way.
  const std::string no_nl = text.substr(0, text.size() - 1);
  p = parse(no_nl);
  ASSERT_TRUE(p.result);
  EXPECT_EQ(p.file.records.size(), 2u);
  EXPECT_FALSE(p.file.header.final_newline);
  EXPECT_EQ(write_text(p.file.header, p.file.records), no_nl);

  // Trailing blank lines.
  p = parse(text + "\n   \n\n");
  ASSERT_TRUE(p.result);
  EXPECT_EQ(p.file.records.size(), 2u);

  // Labels in lower case, not padded to the columns.
  const std::string loose =
      " format iaga-2002 |\n iaga code   spt\n reported XYZF |\n data type Definitive|\n" +
      column_line("SPT", "XYZF") + rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4);
  p = parse(loose);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  EXPECT_EQ(p.file.header.iaga_code(), "spt");
  EXPECT_EQ(p.file.header.data_type(), DataType::definitive);
  EXPECT_EQ(p.file.header.elements[0], "X");
}

TEST(Iaga2002Reader, MidnightAs2400BelongsToTheNextDay) {
  const std::string text = standard_header("SPT", "XYZF", "Definitive", "1-hour") +
                           column_line("SPT", "XYZF") + rec("2013-02-21", "23:00:00.000", 52, 1, 2, 3, 4) +
                           rec("2013-02-21", "24:00:00.000", 52, 1, 2, 3, 4);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  EXPECT_EQ(p.file.records[1].time, at("2013-02-22T00:00:00Z"));
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 3600.0);
  EXPECT_DOUBLE_EQ(*p.file.header.interval_s(), 3600.0);
}

TEST(Iaga2002Reader, SecondHourlyAndDailyIntervals) {
  Parsed p = parse(standard_header("SPT", "XYZF", "Variation", "1-second") + column_line("SPT", "XYZF") +
                   rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4) +
                   rec("2013-02-21", "00:00:01.000", 52, 1, 2, 3, 4));
  ASSERT_TRUE(p.result);
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 1.0);
  EXPECT_DOUBLE_EQ(*p.file.header.interval_s(), 1.0);
  p = parse(standard_header("SPT", "XYZF", "Definitive", "1-day") + column_line("SPT", "XYZF") +
            rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4) +
            rec("2013-02-22", "00:00:00.000", 53, 1, 2, 3, 4));
  ASSERT_TRUE(p.result);
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 86400.0);
  // One record: the interval comes from the header.
  p = parse(standard_header("SPT", "XYZF", "Definitive", "Average 1-Minute (00:30-01:29)") +
            column_line("SPT", "XYZF") + rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4));
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 60.0);
}

TEST(Iaga2002Reader, StartTimeAndDurationComments) {
  const std::string text = standard_header("SPT", "XYZF", "Definitive", "") +
                           " #Start Time           2013-02-21T00:30:00Z                          |\n"
                           " #Duration-in-seconds  3600                                          |\n" +
                           column_line("SPT", "XYZF") + rec("2013-02-21", "00:30:00.000", 52, 1, 2, 3, 4);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result);
  EXPECT_EQ(*p.file.header.start_time(), at("2013-02-21T00:30:00Z"));
  EXPECT_DOUBLE_EQ(*p.file.header.duration_s(), 3600);
  EXPECT_DOUBLE_EQ(p.file.interval_s(), 3600);
}

TEST(Iaga2002Reader, KyotoIndexFileWithItsOwnColumns) {
  const std::string text =
      hline("Format", "IAGA-2002") + hline("Source of Data", "Kyoto University, WDC for Geomagnetism") +
      hline("Station Name", "") + hline("IAGA CODE", "") + hline("Reported", "ASY-D ASY-H SYM-D SYM-H") +
      hline("Data Interval Type", "1-minute") + hline("Data Type", "Provisional") +
      "DATE       TIME         DOY     ASY-D     ASY-H     SYM-D     SYM-H   |\n"
      "2015-03-17 00:00:00.000 076        24        13       -11        18\n"
      "2015-03-17 00:01:00.000 076        25        14       -12     99999\n";
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  const Header& h = p.file.header;
  EXPECT_EQ(h.elements[0], "ASY-D");
  EXPECT_EQ(h.elements[3], "SYM-H");
  EXPECT_DOUBLE_EQ(p.file.records[0].value[3], 18);
  EXPECT_EQ(p.file.records[1].gap[3], Gap::missing);
  EXPECT_EQ(h.data_type(), DataType::provisional);
  EXPECT_EQ(write_text(h, p.file.records), text);
  XyzConverter c;
  EXPECT_TRUE(XyzConverter::make(h, DataType::provisional, "sym.min", c).has_value());
}

TEST(Iaga2002Reader, RealFileDeviationsThatAreUnambiguous) {
  // Values shifted by a column, a blank mandatory header, a NUL fourth column left out.
  const std::string text = hline("Format", "IAGA-2002") + hline("IAGA CODE", "LLO") +
                           hline("Station Name", "") + hline("Reported", "UVWNUL") +
                           "DATE       TIME         DOY     LLOU      LLOV      LLOW      LLONUL |\n"
                           "2020-01-06 00:00:00.000 006       8330.22 -18968.30  39293.03  99999.00\n"
                           "2020-01-06 00:01:00.000 006     8330.47 -18968.92  39292.86\n";
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  ASSERT_EQ(p.file.records.size(), 2u);
  EXPECT_DOUBLE_EQ(p.file.records[0].value[0], 8330.22);
  EXPECT_DOUBLE_EQ(p.file.records[1].value[2], 39292.86);
  EXPECT_TRUE(std::isnan(p.file.records[1].value[3]));
  EXPECT_EQ(p.file.header.field("Station Name"), "");
  EXPECT_EQ(p.file.header.elements[3], "NUL");
}

TEST(Iaga2002Reader, ABlankIagaCodeIsTakenFromTheColumns) {
  const std::string text = hline("Format", "IAGA-2002") + hline("IAGA CODE", "") + hline("Reported", "HDZF") +
                           column_line("ESK", "HDZF") + rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  EXPECT_EQ(p.file.header.elements[1], "D");
  EXPECT_EQ(p.file.header.elements[3], "F");
  XyzConverter c;
  EXPECT_FALSE(XyzConverter::make(p.file.header, DataType::definitive, "t", c).has_value());
  // Columns that do not share a prefix stay as written.
  const Parsed q = parse(hline("Format", "IAGA-2002") + hline("IAGA CODE", "") +
                         "DATE       TIME         DOY     ESKX      ABCY      ESKZ      ESKF   |\n" +
                         rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4));
  ASSERT_TRUE(q.result);
  EXPECT_EQ(q.file.header.elements[0], "ESKX");
}

TEST(Iaga2002Reader, DataWithoutColumnLineWhenReportedNamesTheElements) {
  const std::string text = hline("Format", "IAGA-2002") + hline("IAGA CODE", "SPT") +
                           hline("Reported", "XYZF") + rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4);
  const Parsed p = parse(text);
  ASSERT_TRUE(p.result) << p.result.error->to_string();
  EXPECT_EQ(p.file.header.elements[2], "Z");
  EXPECT_EQ(p.file.records.size(), 1u);
}

struct BadCase {
  const char* name;
  std::string record;  // replaces the second data line
  std::size_t column;
  const char* reason_part;
};

void PrintTo(const BadCase& c, std::ostream* os) {
  *os << c.name;
}

class Iaga2002BadRecord : public ::testing::TestWithParam<BadCase> {};

TEST_P(Iaga2002BadRecord, IsRejectedWithLineColumnAndReason) {
  const BadCase& c = GetParam();
  const std::string head = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
  const std::string good = rec("2013-02-21", "00:01:00.000", 52, 1, 2, 3, 4);
  const std::string text = head + good + c.record + rec("2013-02-21", "00:05:00.000", 52, 5, 6, 7, 8);
  Parsed p = parse(text);
  ASSERT_FALSE(p.result) << c.name;
  EXPECT_EQ(p.result.error->line, 15u) << c.name;
  EXPECT_EQ(p.result.error->column, c.column) << c.name << ": " << p.result.error->to_string();
  EXPECT_NE(p.result.error->to_string().find(c.reason_part), std::string::npos)
      << p.result.error->to_string();
  EXPECT_EQ(p.result.error->to_string().rfind("test.min:15:", 0), 0u) << p.result.error->to_string();

  // With skip_bad, the line is named and passed over; the good lines are kept, never a value of the bad one.
  p = parse(text, {.skip_bad = true});
  ASSERT_TRUE(p.result) << c.name;
  ASSERT_EQ(p.result.skipped.size(), 1u);
  EXPECT_EQ(p.result.skipped[0].line, 15u);
  ASSERT_EQ(p.file.records.size(), 2u);
  EXPECT_DOUBLE_EQ(p.file.records[1].value[0], 5);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, Iaga2002BadRecord,
    ::testing::Values(
        BadCase{"date", "2013-02-3x 00:02:00.000 052      1.00      2.00      3.00      4.00\n", 1, "date"},
        BadCase{"no such date", "2013-02-30 00:02:00.000 061      1.00      2.00      3.00      4.00\n", 1,
                "not a calendar date"},
        BadCase{"time", "2013-02-21 00:0x:00.000 052      1.00      2.00      3.00      4.00\n", 12, "HH:MM"},
        BadCase{"hour 25", "2013-02-21 25:00:00.000 052      1.00      2.00      3.00      4.00\n", 12,
                "not a time of day"},
        BadCase{"doy", "2013-02-21 00:02:00.000 053      1.00      2.00      3.00      4.00\n", 25,
                "day of year"},
        BadCase{"number", "2013-02-21 00:02:00.000 052      1.00      2.x0      3.00      4.00\n", 44,
                "not a number"},
        BadCase{"too many", "2013-02-21 00:02:00.000 052      1.00      2.00      3.00      4.00  5.00\n", 70,
                "more than four"},
        BadCase{"too few", "2013-02-21 00:02:00.000 052      1.00      2.00\n", 48, "2 values"},
        BadCase{"repeat", "2013-02-21 00:01:00.000 052      1.00      2.00      3.00      4.00\n", 12,
                "repeats"},
        BadCase{"backwards", "2013-02-21 00:00:00.000 052      1.00      2.00      3.00      4.00\n", 12,
                "before the previous"}),
    [](const auto& info) {
      std::string n = info.param.name;
      for (char& ch : n)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

TEST(Iaga2002Reader, RejectsWhatIsNotIaga2002) {
  EXPECT_FALSE(parse("").result);
  const Parsed html = parse("<!DOCTYPE html>\n<html><body>Service unavailable</body></html>\n");
  ASSERT_FALSE(html.result);
  EXPECT_EQ(html.result.error->line, 1u);
  EXPECT_NE(html.result.error->reason.find("not an IAGA-2002 header line"), std::string::npos);
  const Parsed other = parse(hline("Format", "IMFV1.22") + column_line("SPT", "XYZF"));
  ASSERT_FALSE(other.result);
  EXPECT_NE(other.result.error->reason.find("not IAGA-2002"), std::string::npos);
  // Two files joined end to end.
  const std::string one = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF") +
                          rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, 4);
  const Parsed joined = parse(one + one);
  ASSERT_FALSE(joined.result);
  EXPECT_EQ(joined.result.error->line, 15u);
  // Wrong column line.
  const Parsed cols = parse(standard_header("SPT", "XYZF", "Definitive") + "DATE TIME DOY SPTX SPTY\n");
  ASSERT_FALSE(cols.result);
  EXPECT_NE(cols.result.error->reason.find("2 element columns"), std::string::npos);
  // A header and no data at all.
  EXPECT_FALSE(parse(standard_header("SPT", "XYZF", "Definitive")).result);
}

TEST(Iaga2002Reader, HeaderWithNoRecordsIsAnEmptySeries) {
  const Parsed p = parse(standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF"));
  ASSERT_TRUE(p.result);
  EXPECT_TRUE(p.file.records.empty());
  EXPECT_EQ(p.file.header.iaga_code(), "SPT");
}

// --- frames ------------------------------------------------------------------------------------

XyzSample convert_one(const std::string& text, DataType type) {
  Parsed p = parse(text);
  EXPECT_TRUE(p.result) << (p.result.error ? p.result.error->to_string() : "");
  XyzConverter c;
  auto e = XyzConverter::make(p.file.header, type, "t", c);
  EXPECT_FALSE(e.has_value()) << (e ? e->to_string() : "");
  return c.convert(p.file.records.at(0));
}

TEST(Iaga2002Frames, HdzToXyzWithDInArcMinutes) {
  // H = 20000 nT, D = 60' = 1°: X = 20000 cos 1° = 19996.953903, Y = 20000 sin 1° = 349.048129.
  const XyzSample s = convert_one(standard_header("SPT", "HDZF", "Definitive") + column_line("SPT", "HDZF") +
                                      rec("2013-02-21", "00:00:00.000", 52, 20000, 60, 40000, 44721.36),
                                  DataType::definitive);
  EXPECT_NEAR(s.x, 19996.953903, 1e-6);
  EXPECT_NEAR(s.y, 349.048129, 1e-6);
  EXPECT_DOUBLE_EQ(s.z, 40000);
  EXPECT_DOUBLE_EQ(s.s, 44721.36);
}

TEST(Iaga2002Frames, DecbasMakesVariationDRelative) {
  MOURA_REQUIRE_SHARED();
  // BOU variation HDZF: DECBAS 5527 (D0 = 552.7'); first record h = 20873.75, d = -9.99'.
  // h d Z: e = h tan d = -60.661877, X = h cos D0 - e sin D0 = 20614.266017,
  // Y = h sin D0 + e cos D0 = 3281.639091 (computed by hand with these numbers). Taking the file's H
  // as the total horizontal instead would give X = 20614.178977: 0.09 nT off.
  File f;
  ASSERT_TRUE(read_file(test::iaga_data("bou20141101vmin.min"), f));
  EXPECT_DOUBLE_EQ(*f.header.decbas_tenth_arcmin(), 5527);
  EXPECT_EQ(f.data_type(), DataType::variation);
  XyzConverter c;
  ASSERT_FALSE(XyzConverter::make(f.header, f.data_type(), f.path, c));
  const XyzSample s = c.convert(f.records[0]);
  EXPECT_NEAR(s.x, 20614.266017, 1e-6);
  EXPECT_NEAR(s.y, 3281.639091, 1e-6);
  EXPECT_DOUBLE_EQ(s.z, 47477.30);
  EXPECT_DOUBLE_EQ(s.s, 52397.33);
  // The same file taken as definitive: DECBAS does not apply, D is absolute.
  ASSERT_FALSE(XyzConverter::make(f.header, DataType::definitive, f.path, c));
  EXPECT_NEAR(c.convert(f.records[0]).y, 20873.75 * std::sin(-9.99 / 60 * M_PI / 180), 1e-9);
}

TEST(Iaga2002Frames, HezRotatedByTheBaselineDeclination) {
  // H = 20000, E = 100 nT, DECBAS 600 (60' = 1°): X = 19995.208662, Y = 449.032898.
  const std::string head = standard_header("SPT", "HEZF", "Variation") +
                           " # DECBAS               600     (Baseline declination value in       |\n";
  const XyzSample s = convert_one(
      head + column_line("SPT", "HEZF") + rec("2013-02-21", "00:00:00.000", 52, 20000, 100, 40000, 44721),
      DataType::variation);
  EXPECT_NEAR(s.x, 19995.208662, 1e-6);
  EXPECT_NEAR(s.y, 449.032898, 1e-6);
  // Without a baseline, H and E are X and Y.
  const XyzSample t = convert_one(standard_header("SPT", "HEZF", "Variation") + column_line("SPT", "HEZF") +
                                      rec("2013-02-21", "00:00:00.000", 52, 20000, 100, 40000, 44721),
                                  DataType::variation);
  EXPECT_DOUBLE_EQ(t.x, 20000);
  EXPECT_DOUBLE_EQ(t.y, 100);
}

TEST(Iaga2002Frames, DhiAndDhzOrders) {
  // D = -30', H = 18000, I = 3900' (65°): X = 17999.314615, Y = -157.077639, Z = 38601.124569.
  const XyzSample s = convert_one(standard_header("SPT", "DHIF", "Definitive") + column_line("SPT", "DHIF") +
                                      rec("2013-02-21", "00:00:00.000", 52, -30, 18000, 3900, 42590),
                                  DataType::definitive);
  EXPECT_NEAR(s.x, 17999.314615, 1e-6);
  EXPECT_NEAR(s.y, -157.077639, 1e-6);
  EXPECT_NEAR(s.z, 38601.124569, 1e-6);
  const XyzSample d = convert_one(standard_header("SPT", "DHZF", "Definitive") + column_line("SPT", "DHZF") +
                                      rec("2013-02-21", "00:00:00.000", 52, -30, 18000, 38601.12, 42590),
                                  DataType::definitive);
  EXPECT_NEAR(d.x, 17999.314615, 1e-6);
  EXPECT_DOUBLE_EQ(d.z, 38601.12);
}

TEST(Iaga2002Frames, GIsKeptAsGNeverTakenForF) {
  Parsed p = parse(standard_header("SPT", "XYZG", "Definitive") + column_line("SPT", "XYZG") +
                   rec("2013-02-21", "00:00:00.000", 52, 1, 2, 3, -0.42));
  ASSERT_TRUE(p.result);
  XyzConverter c;
  ASSERT_FALSE(XyzConverter::make(p.file.header, DataType::definitive, "t", c));
  EXPECT_EQ(c.scalar(), Scalar::g);
  EXPECT_DOUBLE_EQ(c.convert(p.file.records[0]).s, -0.42);
}

TEST(Iaga2002Frames, MissingComponentsStayMissing) {
  const XyzSample s = convert_one(standard_header("SPT", "HDZF", "Definitive") + column_line("SPT", "HDZF") +
                                      rec("2013-02-21", "00:00:00.000", 52, 20000, 99999, 40000, 88888),
                                  DataType::definitive);
  EXPECT_TRUE(std::isnan(s.x));
  EXPECT_TRUE(std::isnan(s.y));
  EXPECT_DOUBLE_EQ(s.z, 40000);
  EXPECT_TRUE(std::isnan(s.s));
}

// --- real files --------------------------------------------------------------------------------

class RealFiles : public ::testing::TestWithParam<const char*> {};

TEST_P(RealFiles, ReadAndWrittenBackByteIdentical) {
  MOURA_REQUIRE_SHARED();
  const auto path = test::iaga_data(GetParam());
  File f;
  const ReadResult r = read_file(path, f);
  ASSERT_TRUE(r) << r.error->to_string();
  EXPECT_FALSE(f.records.empty());
  EXPECT_EQ(write_text(f.header, f.records), test::read_all(path)) << GetParam();
}

INSTANTIATE_TEST_SUITE_P(Shared, RealFiles,
                         ::testing::Values("bou20141101vmin.min", "esk20031029dmin.min",
                                           "esk20031030dmin.min", "esk20031031dmin.min",
                                           "LLO20200106vmin.min", "LLO20200106vsec.sec"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& ch : n)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

TEST(RealFilesContent, EskdalemuirHalloweenValuesAndMetadata) {
  MOURA_REQUIRE_SHARED();
  File f;
  ASSERT_TRUE(read_file(test::iaga_data("esk20031030dmin.min"), f));
  ASSERT_EQ(f.records.size(), 1440u);
  EXPECT_EQ(f.data_type(), DataType::definitive);
  EXPECT_EQ(f.header.field("Station Name"), "Eskdalemuir");
  EXPECT_EQ(f.records[0].time, at("2003-10-30T00:00:00Z"));
  EXPECT_DOUBLE_EQ(f.records[0].value[0], 16569.30);
  EXPECT_DOUBLE_EQ(f.records[0].value[3], 49054.10);
  EXPECT_EQ(f.records.back().time, at("2003-10-30T23:59:00Z"));
}

TEST(Iaga2002Join, FilesInTimeOrderWithOverlapPassedOver) {
  MOURA_REQUIRE_SHARED();
  std::vector<File> files(3);
  ASSERT_TRUE(read_file(test::iaga_data("esk20031031dmin.min"), files[0]));
  ASSERT_TRUE(read_file(test::iaga_data("esk20031029dmin.min"), files[1]));
  ASSERT_TRUE(read_file(test::iaga_data("esk20031029dmin.min"), files[2]));
  Joined j;
  ASSERT_FALSE(join_in_time_order(files, j));
  EXPECT_EQ(j.records.size(), 2880u);
  EXPECT_EQ(j.records.front().time, at("2003-10-29T00:00:00Z"));
  ASSERT_EQ(j.notes.size(), 1u);
  std::vector<File> mixed(2);
  ASSERT_TRUE(read_file(test::iaga_data("esk20031029dmin.min"), mixed[0]));
  ASSERT_TRUE(read_file(test::iaga_data("bou20141101vmin.min"), mixed[1]));
  EXPECT_TRUE(join_in_time_order(mixed, j).has_value());
}

// JoinedParts (dump's join, without a copy) is Joined cut at the files: the same records, notes and errors.
TEST(Iaga2002Join, PartsAreTheJoinedRecordsInPlace) {
  MOURA_REQUIRE_SHARED();
  std::vector<File> files(4);
  ASSERT_TRUE(read_file(test::iaga_data("esk20031031dmin.min"), files[0]));
  ASSERT_TRUE(read_file(test::iaga_data("esk20031029dmin.min"), files[1]));
  ASSERT_TRUE(read_file(test::iaga_data("esk20031030dmin.min"), files[2]));
  // The second half of the 29th and all of the 30th: 720 records overlap the 29th, 1440 the 30th.
  files[3] = files[1];
  files[3].path = "half";
  files[3].records.erase(files[3].records.begin(), files[3].records.begin() + 720);
  files[3].records.insert(files[3].records.end(), files[2].records.begin(), files[2].records.end());
  Joined j;
  JoinedParts p;
  ASSERT_FALSE(join_in_time_order(files, j));
  ASSERT_FALSE(join_in_time_order(files, p));
  EXPECT_EQ(p.first, j.first);
  EXPECT_EQ(p.notes, j.notes);
  ASSERT_EQ(j.notes.size(), 2u);
  EXPECT_EQ(j.records.size(), 3u * 1440u);
  std::size_t i = 0;
  for (const auto& part : p.parts) {
    // In place: each part lies within one file's records.
    EXPECT_TRUE(std::any_of(files.begin(), files.end(), [&](const File& f) {
      return part.data() >= f.records.data() &&
             part.data() + part.size() <= f.records.data() + f.records.size();
    }));
    for (const Record& r : part) {
      ASSERT_LT(i, j.records.size());
      EXPECT_EQ(r.time, j.records[i].time);
      EXPECT_EQ(r.value[0], j.records[i].value[0]);
      ++i;
    }
  }
  EXPECT_EQ(i, j.records.size());
  std::vector<File> mixed(2);
  ASSERT_TRUE(read_file(test::iaga_data("esk20031029dmin.min"), mixed[0]));
  ASSERT_TRUE(read_file(test::iaga_data("bou20141101vmin.min"), mixed[1]));
  const auto ej = join_in_time_order(mixed, j), ep = join_in_time_order(mixed, p);
  ASSERT_TRUE(ej.has_value());
  ASSERT_TRUE(ep.has_value());
  EXPECT_EQ(ej->to_string(), ep->to_string());
}

// Each thread lends its reads one buffer and one batch: a sink that reads another file meanwhile gets its
// own, and both files come out as read alone.
TEST(Iaga2002Stream, ASinkThatReadsAnotherFileMeanwhile) {
  MOURA_REQUIRE_SHARED();
  const auto a = test::iaga_data("LLO20200106vsec.sec"), b = test::iaga_data("esk20031030dmin.min");
  File alone_a, alone_b, inner;
  ASSERT_TRUE(read_file(a, alone_a));
  ASSERT_TRUE(read_file(b, alone_b));
  std::vector<Record> outer;
  Sink sink;
  sink.on_records = [&](std::span<const Record> batch) {
    outer.insert(outer.end(), batch.begin(), batch.end());
    if (inner.records.empty()) {
      ASSERT_TRUE(read_file(b, inner));
    }
  };
  ASSERT_TRUE(read_stream(a, sink));
  ASSERT_EQ(outer.size(), alone_a.records.size());
  for (std::size_t i = 0; i < outer.size(); ++i) {
    ASSERT_EQ(outer[i].time, alone_a.records[i].time);
    ASSERT_EQ(outer[i].value[2], alone_a.records[i].value[2]);
  }
  ASSERT_EQ(inner.records.size(), alone_b.records.size());
  for (std::size_t i = 0; i < inner.records.size(); ++i)
    ASSERT_EQ(inner.records[i].value[0], alone_b.records[i].value[0]);
}

TEST(Iaga2002Stream, BatchesAcrossChunksMatchWholeText) {
  MOURA_REQUIRE_SHARED();
  // The second file is over 1 MiB: read_stream (reads of 128 KiB) carries lines across its read chunks.
  const auto path = test::iaga_data("LLO20200106vsec.sec");
  File f;
  ASSERT_TRUE(read_file(path, f));
  const std::string text = test::read_all(path);
  Parsed p = parse(text);
  ASSERT_TRUE(p.result);
  ASSERT_EQ(p.file.records.size(), f.records.size());
  EXPECT_EQ(f.records.size(), 14401u);
  for (std::size_t i = 0; i < f.records.size(); i += 997) {
    EXPECT_EQ(p.file.records[i].time, f.records[i].time);
    EXPECT_EQ(p.file.records[i].value[1], f.records[i].value[1]);
  }
}

}  // namespace
}  // namespace moura::iaga

namespace moura::iaga {
namespace {

TEST(Iaga2002Reader, FixedColumnFastPathAgreesWithTheGeneralReader) {
  MOURA_REQUIRE_SHARED();
  // A trailing blank makes every record 71 characters, which only the general reader takes.
  const std::string text = test::read_all(test::iaga_data("esk20031030dmin.min"));
  std::string padded;
  std::size_t pos = 0;
  bool in_data = false;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    std::string line = text.substr(pos, nl - pos);
    if (in_data) line += ' ';
    if (line.rfind("DATE", 0) == 0) in_data = true;
    padded += line + "\n";
    pos = nl + 1;
  }
  const Parsed fast = parse(text), general = parse(padded);
  ASSERT_TRUE(fast.result);
  ASSERT_TRUE(general.result);
  ASSERT_EQ(fast.file.records.size(), general.file.records.size());
  for (std::size_t i = 0; i < fast.file.records.size(); ++i) {
    EXPECT_EQ(fast.file.records[i].time, general.file.records[i].time);
    for (std::size_t k = 0; k < 4; ++k) {
      EXPECT_EQ(fast.file.records[i].value[k], general.file.records[i].value[k]);
      EXPECT_EQ(fast.file.records[i].gap[k], general.file.records[i].gap[k]);
    }
  }
}

TEST(Iaga2002Reader, DatesBeyondTheTimeTypeAreRejected) {
  const std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF") +
                           rec("4030-02-21", "00:00:00.000", 52, 1, 2, 3, 4);
  const Parsed p = parse(text);
  ASSERT_FALSE(p.result);
  EXPECT_NE(p.result.error->reason.find("outside the years"), std::string::npos);
}

// parse_head and PartParser: a text read as its head and parts cut at any line ends gives the records and
// header of parse_text; a part with anything parse_text would say something of is unclean.
struct PartsRead {
  bool clean = true;
  bool ordered = true;  // each part's first record after the last before it (the caller's check)
  Header header;
  std::vector<Record> records;
};

PartsRead read_in_parts(std::string_view text, const std::vector<std::size_t>& cuts_after_head,
                        std::size_t pieces = 1) {
  PartsRead out;
  Sink hs;
  hs.on_header = [&](const Header& h) { out.header = h; };
  hs.on_records = [&](std::span<const Record> b) {
    out.records.insert(out.records.end(), b.begin(), b.end());
  };
  const TextHead head = parse_head(text, "test.min", hs);
  if (!head.clean) {
    out.clean = false;
    return out;
  }
  EXPECT_EQ(out.records.size(), 1u);
  EXPECT_EQ(head.first_time, out.records.front().time);
  std::vector<std::size_t> cuts{head.end};
  for (std::size_t c : cuts_after_head) {
    // the first line start at or after head.end + c
    std::size_t at = std::min(text.size(), head.end + c);
    while (at < text.size() && at > head.end && text[at - 1] != '\n')
      ++at;
    if (at > cuts.back()) cuts.push_back(at);
  }
  if (cuts.back() != text.size()) cuts.push_back(text.size());
  TimeNs last = head.first_time;
  for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
    std::vector<Record> part;
    Sink ps;
    ps.on_records = [&](std::span<const Record> b) { part.insert(part.end(), b.begin(), b.end()); };
    PartParser pp(head, ps);
    // fed in `pieces` runs of whole lines
    std::string_view rest = text.substr(cuts[i], cuts[i + 1] - cuts[i]);
    for (std::size_t k = 1; k < pieces && !rest.empty(); ++k) {
      const std::size_t nl = rest.find('\n', rest.size() / 2);
      if (nl == std::string_view::npos) break;
      pp.feed(rest.substr(0, nl + 1));
      rest.remove_prefix(nl + 1);
    }
    if (!rest.empty()) pp.feed(rest);
    const PartResult r = pp.finish();
    if (!r.clean) {
      out.clean = false;
      return out;
    }
    EXPECT_EQ(r.records, part.size());
    if (!part.empty()) {
      EXPECT_EQ(r.first, part.front().time);
      EXPECT_EQ(r.last, part.back().time);
      if (r.first <= last) out.ordered = false;
      last = r.last;
    }
    out.records.insert(out.records.end(), part.begin(), part.end());
  }
  return out;
}

bool same_records(const std::vector<Record>& a, const std::vector<Record>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i].time != b[i].time || a[i].gap != b[i].gap) return false;
    for (std::size_t k = 0; k < 4; ++k)
      if (std::memcmp(&a[i].value[k], &b[i].value[k], sizeof(double)) != 0) return false;
  }
  return true;
}

TEST(Iaga2002Reader, FixedColumnFastPathAgreesWithTheGeneralReaderOnSeededValues) {
  // Records of every kind of value field (blanks, signs, leading zeros, the sentinels, damaged ones), read
  // as they are (the fast path takes the conformant ones) and with a trailing blank (the general path).
  // Each field keeps a leading blank: ten characters glued to the next field are read by their columns on
  // the fast path and refused by the general one, as before.
  std::mt19937_64 rng(2026);
  const auto field = [&rng]() -> std::string {
    switch (rng() % 10) {
      case 0:
        return std::array<const char*, 4>{"  99999.00", "  88888.00", "  99999.90", "  88888.80"}[rng() % 4];
      case 1:
        return "     -0.00";
      case 2:
        return fmt::format("{:>10}", fmt::format("{}{:0{}}.{:02}", rng() % 2 ? "-" : "", rng() % 1000,
                                                 1 + rng() % 5, rng() % 100));
      case 3: {
        std::string f = fmt::format("{:>10.2f}", static_cast<double>(rng() % 100000) / 100.0);
        f[1 + rng() % 9] = " -.+x0|9"[rng() % 8];  // damaged
        return f;
      }
      default:
        return fmt::format("{:>10.2f}",
                           static_cast<double>(static_cast<std::int64_t>(rng() % 2000000000) - 1000000000) /
                               std::pow(10.0, static_cast<double>(5 + rng() % 4)));
    }
  };
  for (int round = 0; round < 40; ++round) {
    std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
    std::string padded = text;
    for (int i = 0; i < 1000; ++i) {
      const std::string line =
          fmt::format("2013-02-21 {:02d}:{:02d}:{:02d}.{:03d} 052   {}{}{}{}", i / 60 % 24, i % 60, round,
                      round % 3 ? 0 : 7, field(), field(), field(), field());
      text += line + "\n";
      padded += line + " \n";
    }
    const Parsed fast = parse(text, {.skip_bad = true}), general = parse(padded, {.skip_bad = true});
    ASSERT_TRUE(fast.result);
    ASSERT_TRUE(general.result);
    ASSERT_EQ(fast.result.skipped.size(), general.result.skipped.size());
    for (std::size_t i = 0; i < fast.result.skipped.size(); ++i)
      EXPECT_EQ(fast.result.skipped[i].line, general.result.skipped[i].line);  // (a column at the end moves)
    ASSERT_EQ(fast.file.records.size(), general.file.records.size());
    EXPECT_GT(fast.file.records.size(), 500u);
    EXPECT_TRUE(same_records(fast.file.records, general.file.records)) << round;
  }
}

// What Sink::summary gathers, against the records the general sink is given, summed.
RecordSummary summed(const std::vector<Record>& records) {
  RecordSummary s;
  s.add(records);
  return s;
}

std::vector<std::string> messages(const ReadResult& r) {
  std::vector<std::string> out;
  for (const Error& e : r.skipped)
    out.push_back("skipped " + e.to_string());
  if (r.error) out.push_back(r.error->to_string());
  return out;
}

// The same without the columns (a trailing blank moves a column at the end of a line).
std::vector<std::string> places(const ReadResult& r) {
  std::vector<std::string> out;
  for (const Error& e : r.skipped)
    out.push_back(fmt::format("skipped {} {} {}", e.line, e.field, e.reason));
  if (r.error) out.push_back(fmt::format("{} {} {}", r.error->line, r.error->field, r.error->reason));
  return out;
}

TEST(Iaga2002Reader, ASummarySinkAgreesWithTheRecordsOnSeededValues) {
  // The summing sink takes the conformant records without making them (record_fixed_summary): on records of
  // every kind of value field (the sentinels in both accuracies, written with leading zeros too, signs,
  // damaged fields, each keeping a leading blank as in the test above), other layouts among them, damaged
  // times and DOYs, repeated and backward times, it must give the summary of the records the general sink is
  // given and the same messages, with and without --skip-bad; and the same again against the general path
  // alone (every record with a trailing blank), since the records sink's fast path shares the time's test.
  std::mt19937_64 rng(20261223);
  const auto field = [&rng]() -> std::string {
    switch (rng() % 12) {
      case 0:
        return std::array<const char*, 4>{"  99999.00", "  88888.00", "  99999.90", "  88888.80"}[rng() % 4];
      case 1:
        return std::array<const char*, 10>{" 099999.00", " 099999.90", " -99999.00", "  99999.01",
                                           "  88888.81", "  99999.99", "    --1.00", "  - 12.00",
                                           "   -1-2.00", "   1 2.00"}[rng() % 10];  // the last four bad
      case 2:
        return "     -0.00";
      case 3:
        return fmt::format("{:>10}", fmt::format("{}{:0{}}.{:02}", rng() % 2 ? "-" : "", rng() % 1000,
                                                 1 + rng() % 5, rng() % 100));
      case 4: {
        std::string f = fmt::format("{:>10.2f}", static_cast<double>(rng() % 10000000) / 100.0);
        if (rng() % 4 == 0) f[1 + rng() % 9] = " -.+x0|9"[rng() % 8];  // damaged, now and then
        return f;
      }
      default:
        return fmt::format("{:>10.2f}",
                           static_cast<double>(static_cast<std::int64_t>(rng() % 2000000000) - 1000000000) /
                               std::pow(10.0, static_cast<double>(5 + rng() % 4)));
    }
  };
  int with_gaps = 0, failed = 0;
  for (int round = 0; round < 60; ++round) {
    std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
    std::string padded = text;  // each record with a trailing blank: the general path alone reads them
    const bool damaged = round % 3 != 0;  // a third of the rounds only good lines
    for (int i = 0; i < 1500; ++i) {
      const int minute = i + 1380;  // over midnight: a new day on the general path
      const int day = 21 + minute / 1440;
      std::string line = fmt::format("2013-02-{:02d} {:02d}:{:02d}:{:02d}.000 {:03d}   ", day,
                                     minute / 60 % 24, minute % 60, round % 60, 31 + day);
      for (int k = 0; k < 4; ++k) {
        std::string f = field();
        if (!damaged) f = fmt::format("{:>10.2f}", static_cast<double>(rng() % 5000000) / 100.0);
        if (!damaged && rng() % 50 == 0) f = "  99999.00";
        line += f;
      }
      if (damaged && rng() % 97 == 0) line = line.substr(0, 30) + " 1.5 2.25 -3 4";    // another layout
      if (damaged && rng() % 211 == 0) line.replace(14, 2, "00");                      // a time back
      if (damaged && rng() % 53 == 0) line[10 + rng() % 20] = " :.0x9-\t"[rng() % 8];  // the time or DOY
      text += line + "\n";
      padded += line + " \n";
      if (damaged && rng() % 301 == 0) {  // a time repeated
        text += line + "\n";
        padded += line + " \n";
      }
    }
    for (const bool skip : {false, true}) {
      const Parsed general = parse(text, {.skip_bad = skip});
      RecordSummary sum;
      Header header;
      Sink sink;
      sink.on_header = [&](const Header& h) { header = h; };
      sink.on_records = [](std::span<const Record>) { FAIL() << "on_records called beside a summary"; };
      sink.summary = &sum;
      const ReadResult r = parse_text(text, "test.min", sink, {.skip_bad = skip});
      ASSERT_EQ(messages(r), messages(general.result)) << round;
      EXPECT_EQ(sum, summed(general.file.records)) << round << " " << skip;
      // and against the general path alone (the records sink's fast path shares the time's test)
      const Parsed slow = parse(padded, {.skip_bad = skip});
      ASSERT_EQ(places(r), places(slow.result)) << round;
      EXPECT_EQ(sum, summed(slow.file.records)) << round << " " << skip;
      EXPECT_EQ(header.column_line, general.file.header.column_line);
      EXPECT_EQ(header.layout.width, general.file.header.layout.width);
      if (!general.result) ++failed;
      for (std::size_t k = 0; k < 4; ++k)
        with_gaps += sum.missing[k] > 0;
    }
  }
  EXPECT_GT(failed, 10);  // the damaged rounds without --skip-bad stop, as the general reader does
  EXPECT_GT(with_gaps, 100);
}

TEST(Iaga2002Parts, PartsSummedAgreeWithTheRecordsOfTheWholeText) {
  // Head and parts with summing sinks (as `moura iaga info` reads a large file), cut anywhere: merged, the
  // summary of the whole text's records.
  std::mt19937_64 rng(20261224);
  std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
  for (int i = 0; i < 4000; ++i) {
    const TimeNs t = at("2013-12-31T20:00:00Z") + static_cast<TimeNs>(i) * 60 * kNsPerSecond;
    const std::string iso = format_iso8601(t);
    const int doy = static_cast<int>(day_of_year(civil_from_days(floor_div(t, kNsPerDay))));
    if (i % 701 == 3) {
      text += fmt::format("{} {}.000 {:03d}      {}\n", iso.substr(0, 10), iso.substr(11, 8), doy,
                          "1.5 2.25 -3 4");
      continue;
    }
    const auto v = [&rng]() {
      const std::uint64_t k = rng() % 40;
      return k == 0   ? 99999.0
             : k == 1 ? 88888.0
             : k == 2 ? 99999.9
             : k == 3 ? 88888.8
                      : static_cast<double>(rng() % 9000000) / 100.0 - 20000;
    };
    text += rec(iso.substr(0, 10), iso.substr(11, 8) + ".000", doy, v(), v(), v(), v());
  }
  const Parsed whole = parse(text);
  ASSERT_TRUE(whole.result);
  const RecordSummary expected = summed(whole.file.records);
  EXPECT_GT(expected.missing[0], 50u);
  for (int round = 0; round < 40; ++round) {
    RecordSummary sum;
    Sink hs;
    hs.summary = &sum;
    const TextHead head = parse_head(text, "test.min", hs);
    ASSERT_TRUE(head.clean);
    std::vector<std::size_t> cuts{head.end};
    for (std::size_t k = 0, n = rng() % 6; k < n; ++k) {
      std::size_t c = head.end + rng() % (text.size() - head.end);
      while (c < text.size() && text[c - 1] != '\n')
        ++c;
      cuts.push_back(c);
    }
    cuts.push_back(text.size());
    std::sort(cuts.begin(), cuts.end());
    cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
    for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
      RecordSummary part;
      Sink ps;
      ps.summary = &part;
      PartParser pp(head, ps);
      pp.feed(std::string_view(text).substr(cuts[i], cuts[i + 1] - cuts[i]));
      const PartResult r = pp.finish();
      ASSERT_TRUE(r.clean) << round;
      EXPECT_EQ(r.records, part.records);
      sum.merge(part);
    }
    EXPECT_EQ(sum, expected) << round;
  }
}

TEST(Iaga2002Parts, HeadAndPartsCutAnywhereGiveTheRecordsOfTheWholeText) {
  std::mt19937_64 rng(20261222);
  std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
  for (int i = 0; i < 3000; ++i) {
    const TimeNs t = at("2013-12-31T22:00:00Z") + static_cast<TimeNs>(i) * 60 * kNsPerSecond;
    const std::string iso = format_iso8601(t);
    const CivilDate d = civil_from_days(floor_div(t, kNsPerDay));
    const int doy = static_cast<int>(day_of_year(d));
    const double v = static_cast<double>(rng() % 2000000) / 100.0 - 10000.0;
    if (i % 997 == 5) {
      text += fmt::format("{} {}.000 {:03d}      {}\n", iso.substr(0, 10), iso.substr(11, 8), doy,
                          "1.5 2.25 -3 4");  // not the fixed columns
    } else {
      text += rec(iso.substr(0, 10), iso.substr(11, 8) + ".000", doy, v, i % 401 == 0 ? 99999.0 : -v, 3.0,
                  i % 503 == 0 ? 88888.0 : 44000.0);
    }
    if (i % 1201 == 7) text += "   \n";  // a blank line
  }
  for (const bool crlf : {false, true}) {
    std::string t = text;
    if (crlf)
      for (std::size_t p = 0; (p = t.find('\n', p)) != std::string::npos; p += 2)
        t.insert(p, 1, '\r');
    const Parsed whole = parse(t);
    ASSERT_TRUE(whole.result);
    ASSERT_EQ(whole.file.records.size(), 3000u);
    for (int round = 0; round < 40; ++round) {
      std::vector<std::size_t> cuts;
      const std::size_t n = rng() % 6;
      for (std::size_t k = 0; k < n; ++k)
        cuts.push_back(rng() % t.size());
      std::sort(cuts.begin(), cuts.end());
      const PartsRead p = read_in_parts(t, cuts, 1 + round % 3);
      ASSERT_TRUE(p.clean) << round;
      EXPECT_TRUE(p.ordered);
      EXPECT_TRUE(same_records(p.records, whole.file.records)) << round;
      EXPECT_EQ(p.header.column_line, whole.file.header.column_line);
      EXPECT_EQ(p.header.elements, whole.file.header.elements);
      EXPECT_EQ(p.header.layout.width, whole.file.header.layout.width);
      EXPECT_EQ(p.header.layout.decimals, whole.file.header.layout.decimals);
      EXPECT_EQ(p.header.lines.size(), whole.file.header.lines.size());
      EXPECT_EQ(p.header.line_ending, whole.file.header.line_ending);
    }
  }
  // A file of the shared data, cut at every 1000th byte.
  MOURA_REQUIRE_SHARED();
  const std::string esk = test::read_all(test::iaga_data("esk20031029dmin.min"));
  const Parsed whole = parse(esk);
  ASSERT_TRUE(whole.result);
  std::vector<std::size_t> cuts;
  for (std::size_t c = 0; c < esk.size(); c += 1000)
    cuts.push_back(c);
  const PartsRead p = read_in_parts(esk, cuts);
  ASSERT_TRUE(p.clean);
  EXPECT_TRUE(same_records(p.records, whole.file.records));
}

TEST(Iaga2002Parts, WhatTheReaderWouldSaySomethingOfIsUnclean) {
  std::string text = standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF");
  for (int i = 0; i < 600; ++i)
    text +=
        rec("2013-02-21", fmt::format("{:02d}:{:02d}:00.000", i / 60, i % 60), 52, 1.0 + i, 2.0, 3.0, 4.0);
  const std::vector<std::size_t> cuts{10000, 20000, 30000};
  ASSERT_TRUE(read_in_parts(text, cuts).clean);
  const auto damaged = [&](std::size_t line, const std::string& with) {
    std::string t = text;
    std::size_t p = 0;
    for (std::size_t i = 0; i < line; ++i)
      p = t.find('\n', p) + 1;
    t.replace(p, t.find('\n', p) - p, with);
    return t;
  };
  const std::size_t first_record = 13;  // lines before it: 12 header lines and the column line
  // In a part: a bad value, a bad date, a comment among the records, a repeated time.
  for (const std::string& bad :
       {std::string("2013-02-21 05:00:00.000 052        1.00      x.00      3.00      4.00"),
        std::string("2013-02-30 05:00:00.000 052        1.00      2.00      3.00      4.00"),
        std::string(" # a comment"),
        std::string("2013-02-21 04:59:00.000 052        1.00      2.00      3.00      4.00")})
    EXPECT_FALSE(read_in_parts(damaged(first_record + 300, bad), cuts).clean) << bad;
  // The reader with --skip-bad would pass the bad value over: still unclean in a part.
  // In the head: an error, or no record at all.
  EXPECT_FALSE(read_in_parts(damaged(2, "not a header line at all"), cuts).clean);
  EXPECT_FALSE(
      read_in_parts(standard_header("SPT", "XYZF", "Definitive") + column_line("SPT", "XYZF"), cuts).clean);
  // A time that goes back across a cut: each part clean, their order not (the caller's check).
  std::string back = text;
  const std::size_t at_cut = back.find('\n', back.size() / 2) + 1;  // the line after it goes back an hour
  const std::string earlier = rec("2013-02-21", "00:30:30.000", 52, 1.0, 2.0, 3.0, 4.0);
  back.insert(at_cut, earlier);
  const PartsRead p = read_in_parts(back, {at_cut - parse_head(back, "t", {}).end});
  EXPECT_TRUE(p.clean);
  EXPECT_FALSE(p.ordered);
  EXPECT_FALSE(parse(back).result);  // the reader says so
}

}  // namespace
}  // namespace moura::iaga
