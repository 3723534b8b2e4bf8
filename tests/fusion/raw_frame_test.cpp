#include "fusion/raw_frame.hpp"

#include <gtest/gtest.h>

#include <string>

namespace moura {
namespace {

RawFrame sample_frame() {
  RawFrame f;
  f.time = *parse_iso8601("2013-02-21T12:00:00.5Z");
  f.seq = 4294967295u;
  f.set = {-8124, 501, 12628, 8627, 327, 9887};
  f.reset = {8148, -517, -12618, -8657, -309, -9893};
  f.vreg = 5.000343;
  f.tmp1 = 0.666;
  f.tmp2 = -0.969;
  f.acc = {0.178751, 0.835132, -0.419351};
  f.coil = {0, -65000, 0, 0, 0, 130000};
  return f;
}

TEST(RawFrame, Crc32IsZlibsIeee8023) {
  EXPECT_EQ(crc32_of("123456789"), 0xCBF43926u);  // the standard check value of CRC-32/ISO-HDLC
}

TEST(RawFrame, WrittenLineParsesBackToTheSameFrame) {
  std::string line;
  append_raw_frame(line, sample_frame());
  ASSERT_EQ(line.back(), '\n');
  line.pop_back();
  RawFrame back;
  const auto e = parse_raw_frame(line, back);
  ASSERT_FALSE(e) << e->field << ": " << e->reason;
  const RawFrame f = sample_frame();
  EXPECT_EQ(back.time, f.time);
  EXPECT_EQ(back.seq, f.seq);
  EXPECT_EQ(back.set, f.set);
  EXPECT_EQ(back.reset, f.reset);
  EXPECT_EQ(back.vreg, f.vreg);
  EXPECT_EQ(back.tmp2, f.tmp2);
  EXPECT_EQ(back.acc, f.acc);
  EXPECT_EQ(back.coil, f.coil);
  EXPECT_TRUE(back.has_crc);
}

TEST(RawFrame, CrcCoversTheBytesBeforeTheLastComma) {
  std::string line;
  append_raw_frame(line, sample_frame());
  line.pop_back();
  const std::size_t last_comma = line.rfind(',');
  EXPECT_EQ(line.substr(last_comma + 1), [&] {
    char buf[9];
    std::snprintf(buf, sizeof buf, "%08x", crc32_of(std::string_view(line).substr(0, last_comma)));
    return std::string(buf);
  }());
}

TEST(RawFrame, DamagedByteFailsTheCrcAndSaysWhere) {
  std::string line;
  append_raw_frame(line, sample_frame());
  line.pop_back();
  line[line.find("12628")] = '2';  // z1_set 12628 → 22628: still a number, only the CRC can tell
  RawFrame f;
  const auto e = parse_raw_frame(line, f);
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->crc);
  EXPECT_EQ(e->field, "crc");
  EXPECT_EQ(e->column, line.rfind(',') + 2);
}

TEST(RawFrame, EmptyCrcIsAccepted) {
  std::string line;
  append_raw_frame(line, sample_frame(), false);
  line.pop_back();
  EXPECT_EQ(line.back(), ',');
  RawFrame f;
  EXPECT_FALSE(parse_raw_frame(line + "\r", f));  // CRLF files too
  EXPECT_FALSE(f.has_crc);
}

TEST(RawFrame, MalformedFieldsAreLocatedByColumnAndName) {
  std::string good;
  append_raw_frame(good, sample_frame(), false);
  good.pop_back();
  struct Case {
    std::string from, to, field;
  };
  const Case cases[] = {
      {"2013-02-21T12:00:00.500Z", "2013-02-30T12:00:00Z", "time_utc"},
      {"2013-02-21T12:00:00.500Z", "2013-02-21T12:00:00.5", "time_utc"},
      {",4294967295,", ",4294967296,", "seq"},
      {",-8124,", ",-81x4,", "x1_set"},
      {",-517,", ",,", "y1_reset"},
      {",5.000343,", ",0,", "vreg"},
      {",5.000343,", ",nan,", "vreg"},
      {",0.835132,", ",inf,", "acc_y"},
      {",130000,", ",1e999,", "coil_z2"},
  };
  for (const Case& c : cases) {
    std::string line = good;
    const std::size_t at = line.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    line.replace(at, c.from.size(), c.to);
    RawFrame f;
    const auto e = parse_raw_frame(line, f);
    ASSERT_TRUE(e) << line;
    EXPECT_EQ(e->field, c.field) << line;
    EXPECT_GT(e->column, 0u);
    EXPECT_FALSE(e->crc);
  }
  RawFrame f;
  auto e = parse_raw_frame(good.substr(0, 60), f);  // a line cut short
  ASSERT_TRUE(e);
  EXPECT_NE(e->reason.find("missing"), std::string::npos);
  e = parse_raw_frame(good + ",extra", f);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->field, "crc");
}

TEST(RawFrame, HeaderMustBeCsvV1) {
  EXPECT_FALSE(check_raw_frame_header(kRawFrameHeader));
  EXPECT_FALSE(check_raw_frame_header(std::string(kRawFrameHeader) + "\r"));
  std::string swapped(kRawFrameHeader);
  swapped.replace(swapped.find("x1_set,x1_reset"), 15, "x1_reset,x1_set");
  const auto e = check_raw_frame_header(swapped);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->field, "x1_reset");
  EXPECT_EQ(e->column, swapped.find("x1_reset") + 1);
  EXPECT_TRUE(check_raw_frame_header("time_utc,seq"));
  EXPECT_TRUE(check_raw_frame_header(std::string(kRawFrameHeader) + ",more"));
}

}  // namespace
}  // namespace moura
