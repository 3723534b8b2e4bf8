#include "fusion/raw_frame.hpp"

#include <gtest/gtest.h>
#include <zlib.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <iterator>
#include <random>
#include <string>

#include "core/number_text.hpp"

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

TEST(RawFrame, Crc32IsZlibsOnEveryLengthAndAlignment) {
  std::mt19937_64 rng(32);
  std::string bytes(4096 + 64, '\0');
  for (char& c : bytes)
    c = static_cast<char>(rng());
  for (std::size_t offset = 0; offset < 16; ++offset)
    for (std::size_t n = 0; n <= 4096; n += n < 300 ? 1 : 97) {
      const std::string_view v(bytes.data() + offset, n);
      const auto zlib = static_cast<std::uint32_t>(
          ::crc32_z(::crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(v.data()), v.size()));
      ASSERT_EQ(crc32_of(v), zlib) << "offset " << offset << ", " << n << " bytes";
    }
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
      {",-8124,", ",+-8124,", "x1_set"},  // one sign only: "+-" is not a number
      {",-8124,", ",++8124,", "x1_set"},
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

// parse_raw_frame tries a one-pass path first and leaves everything unusual to the full parser: over
// seeded damage of every kind (a byte changed, removed, doubled; numbers in forms that from_chars
// reads but the fast path does not), both give the same frame to the bit or the same error.
TEST(RawFrame, FastPathAgreesWithTheFullParser) {
  const char kBytes[] = "0123456789-+.,eE xZT:\r";
  const char* const kNumbers[] = {"+5",
                                  "-0",
                                  "-0.000",
                                  "1e3",
                                  "1E-2",
                                  ".5",
                                  "5.",
                                  "007",
                                  "1.5e",
                                  "inf",
                                  "nan",
                                  "0x10",
                                  "+-3",
                                  "--3",
                                  "1..2",
                                  "12345678901234567890",
                                  "9007199254740993",
                                  "0.1234567890123456789012",
                                  "123456789.123456789"};
  std::mt19937_64 rng(15);
  std::size_t fast_agreed = 0, errors = 0;
  RawFrameDay day;  // kept from line to line, as the reader does: the same day, or the next, or another
  for (int k = 0; k < 20000; ++k) {
    RawFrame f0 = sample_frame();
    f0.seq = static_cast<std::uint32_t>(rng());
    f0.time += static_cast<TimeNs>(rng() % 1000000) * 1000;
    if (k % 7 == 0) f0.time += static_cast<TimeNs>(rng() % 3) * kNsPerDay - 43200 * kNsPerSecond;
    for (auto& v : f0.set)
      v = static_cast<double>(static_cast<int>(rng() % 60000) - 30000) / (rng() % 2 ? 1.0 : 8.0);
    f0.vreg = 5 + static_cast<double>(rng() % 1000000) * 1e-6;
    std::string line;
    append_raw_frame(line, f0, rng() % 4 != 0);
    line.pop_back();
    switch (k % 5) {
      case 0:
        break;
      case 1:
        line[rng() % line.size()] = kBytes[rng() % (sizeof kBytes - 1)];
        break;
      case 2:
        line.erase(rng() % line.size(), 1);
        break;
      case 3: {
        const std::size_t at = rng() % line.size();
        line.insert(at, 1, line[at]);
        break;
      }
      case 4: {  // one field replaced by another spelling of a number
        std::size_t start = 0;
        for (std::size_t n = rng() % 26; n > 0 && start != std::string::npos; --n)
          start = line.find(',', start) + 1;
        const std::size_t end = line.find(',', start);
        if (start != std::string::npos && end != std::string::npos)
          line.replace(start, end - start, kNumbers[rng() % std::size(kNumbers)]);
        break;
      }
    }
    RawFrame a, b;
    if (k % 11 == 0) {  // a space for the T: parse_iso8601 takes it, the fast path leaves it to it
      const std::size_t t = line.find('T');
      if (t != std::string::npos && t < 12) line[t] = ' ';
    }
    const auto ea = k % 2 ? parse_raw_frame(line, a, day) : parse_raw_frame(line, a);
    const auto eb = parse_raw_frame_reference(line, b);
    ASSERT_EQ(ea.has_value(), eb.has_value()) << line;
    if (ea) {
      ++errors;
      EXPECT_EQ(ea->column, eb->column) << line;
      EXPECT_EQ(ea->field, eb->field) << line;
      EXPECT_EQ(ea->reason, eb->reason) << line;
      EXPECT_EQ(ea->crc, eb->crc) << line;
      continue;
    }
    ++fast_agreed;
    EXPECT_EQ(a.time, b.time) << line;
    EXPECT_EQ(a.seq, b.seq) << line;
    EXPECT_EQ(std::memcmp(a.set.data(), b.set.data(), sizeof a.set), 0) << line;
    EXPECT_EQ(std::memcmp(a.reset.data(), b.reset.data(), sizeof a.reset), 0) << line;
    EXPECT_EQ(std::memcmp(&a.vreg, &b.vreg, sizeof a.vreg), 0) << line;
    EXPECT_EQ(std::memcmp(&a.tmp1, &b.tmp1, sizeof a.tmp1), 0) << line;
    EXPECT_EQ(std::memcmp(&a.tmp2, &b.tmp2, sizeof a.tmp2), 0) << line;
    EXPECT_EQ(std::memcmp(a.acc.data(), b.acc.data(), sizeof a.acc), 0) << line;
    EXPECT_EQ(std::memcmp(a.coil.data(), b.coil.data(), sizeof a.coil), 0) << line;
    EXPECT_EQ(a.has_crc, b.has_crc) << line;
  }
  // Both kinds were seen in numbers: many good lines, many errors.
  EXPECT_GT(fast_agreed, 4000u);
  EXPECT_GT(errors, 4000u);
}

TEST(RawFrame, KeptDayGivesTheTimesOfParseIso8601) {
  RawFrameDay day;
  for (const char* t : {"2013-02-21T23:59:59Z", "2013-02-21T24:00:00Z", "2013-02-22T00:00:01.25Z",
                        "2013-02-21T12:00:00.123456789123Z", "2013-02-21 12:00:01Z", "2016-02-29T00:00:00Z",
                        "2016-02-29T23:59:59.5Z", "2013-02-21T12:00:02Z"}) {
    RawFrame f = sample_frame();
    f.time = *parse_iso8601(t);
    std::string line;
    append_raw_frame(line, f);
    line.pop_back();
    line.replace(0, line.find(','), t);  // the time as written here, not as append_raw_frame writes it
    const std::size_t last_comma = line.rfind(',');
    line.replace(last_comma + 1, std::string::npos,
                 hex8(crc32_of(std::string_view(line).substr(0, last_comma))));
    RawFrame back;
    const auto e = parse_raw_frame(line, back, day);
    ASSERT_FALSE(e) << t << ": " << e->reason;
    EXPECT_EQ(back.time, *parse_iso8601(t)) << t;
  }
}

TEST(RawFrame, PlainDecimalIsFromCharsOrDeclines) {
  // Plain numbers: the same double as from_chars, to the bit; other forms: declined (nullptr).
  std::mt19937_64 rng(7);
  for (int k = 0; k < 200000; ++k) {
    char buf[64];
    const int decimals = static_cast<int>(rng() % 10);
    const auto whole = static_cast<long long>(rng() % 100000000000ULL) - 50000000000LL;
    int n = std::snprintf(buf, sizeof buf, "%lld", whole / (1LL << (rng() % 40)));
    if (decimals > 0) {
      n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), ".%0*llu", decimals,
                         static_cast<unsigned long long>(rng() % 1000000000ULL) %
                             static_cast<unsigned long long>(std::pow(10, decimals)));
    }
    double fast = 0, slow = 0;
    const char* end = parse_plain_decimal(buf, buf + n, fast);
    const auto r = std::from_chars(buf, buf + n, slow);
    ASSERT_EQ(r.ec, std::errc()) << buf;
    if (!end) continue;  // declined (too many digits): from_chars decides
    ASSERT_EQ(end, r.ptr) << buf;
    ASSERT_EQ(std::memcmp(&fast, &slow, sizeof fast), 0) << buf << " " << fast << " " << slow;
  }
  double v = 0;
  for (const char* s :
       {"1e3", ".5", "5.", "inf", "nan", "-", "", "12345678901234567890", "9007199254740993"}) {
    EXPECT_EQ(parse_plain_decimal(s, s + std::strlen(s), v), nullptr) << s;
  }
  const char* z = "-0";
  ASSERT_EQ(parse_plain_decimal(z, z + 2, v), z + 2);
  EXPECT_TRUE(std::signbit(v));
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
