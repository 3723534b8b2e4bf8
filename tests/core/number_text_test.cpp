// append_fixed_as_fmt gives fmt's "{:.Nf}" text to the byte: over seeded decimals of every width the
// IAGA-2002 reader parses (its fast path), over converted values that are no such decimal (fmt's path),
// and at the edges (negative zero, the sentinels, the bound of the fast path).
#include <gtest/gtest.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>

#include <fmt/format.h>

#include "core/number_text.hpp"

namespace {

std::string ours(double v, int decimals) {
  std::string s;
  moura::append_fixed_as_fmt(s, v, decimals);
  return s;
}

std::string theirs(double v, int decimals) {
  return fmt::format("{:.{}f}", v, decimals);
}

constexpr double kPow10[] = {1, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11};

TEST(NumberText, FixedAsFmtOnParsedDecimals) {
  std::mt19937_64 rng(17);
  int checked = 0;
  for (int decimals = 0; decimals <= 9; ++decimals)
    for (int digits = 1; digits <= 16; ++digits) {
      const auto top = static_cast<std::uint64_t>(std::pow(10.0, digits));
      std::uniform_int_distribution<std::uint64_t> m_of(0, top - 1);
      for (int i = 0; i < 2000; ++i) {
        const std::uint64_t m = m_of(rng);
        // As the reader makes it: the mantissa over an exact power of ten, the sign after.
        double v = static_cast<double>(m) / kPow10[decimals];
        if (i % 2) v = -v;
        // The value printed with the file's decimals, and with more and fewer (a column of other width).
        for (int d : {decimals, decimals + 1, decimals - 1, 2})
          if (d >= 0 && d <= 11) {
            ASSERT_EQ(ours(v, d), theirs(v, d)) << "m=" << m << " decimals=" << decimals << " d=" << d;
            ++checked;
          }
      }
    }
  EXPECT_GT(checked, 900000);
}

TEST(NumberText, FixedAsFmtOnOtherValues) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int i = 0; i < 200000; ++i) {
    // X Y Z from H D: products of decimals and cosines, of every magnitude.
    const double v = unit(rng) * std::pow(10.0, (i % 34) - 12);
    for (int d : {0, 1, 2, 3, 6, 9})
      ASSERT_EQ(ours(v, d), theirs(v, d)) << fmt::format("{:.17g} d={}", v, d);
  }
}

TEST(NumberText, FixedAsFmtAtTheEdges) {
  const double edges[] = {0.0,
                          -0.0,
                          99999.0,
                          88888.0,
                          99999.9,
                          88888.8,
                          -99999.0,
                          0.005,
                          -0.005,
                          0.015,
                          0.125,
                          -0.125,
                          2.5,
                          -2.5,
                          0.5,
                          1e-300,
                          -1e-300,
                          1e13,
                          -1e13,
                          1.125e13,
                          9e15,
                          1e16,
                          1e300,
                          -1e300,
                          12345.675,
                          12345.665,
                          4503599627370495.5,
                          1125899906842623.0,
                          1125899906842624.0,
                          11258999068.42624,
                          112589990684.2624,
                          0.1 + 0.2};
  for (double v : edges)
    for (int d = 0; d <= 9; ++d)
      EXPECT_EQ(ours(v, d), theirs(v, d)) << fmt::format("{:.17g} d={}", v, d);
  EXPECT_EQ(ours(-0.0, 2), "-0.00");  // fmt's sign of negative zero, kept
  EXPECT_EQ(ours(12.5, 0), "12");     // no point with no decimals; a tie rounds to even, as fmt does
}

// write_fixed before its fixed-width fast path (one digit pair a loop step), the reference for the
// text it must keep: the calibrated CSV's bytes.
std::string loop_fixed(double v, int decimals) {
  const double scaled = v * kPow10[decimals];
  if (!(std::abs(scaled) < 9.0e15)) {
    char b[48];
    return std::string(b, std::to_chars(b, b + 40, v).ptr);
  }
  const auto n = static_cast<std::int64_t>(scaled < 0 ? scaled - 0.5 : scaled + 0.5);
  auto u = static_cast<std::uint64_t>(n < 0 ? -n : n);
  std::string digits;
  for (int i = 0; i < decimals; ++i) {
    digits.insert(digits.begin(), static_cast<char>('0' + u % 10));
    u /= 10;
  }
  if (decimals > 0) digits.insert(digits.begin(), '.');
  do {
    digits.insert(digits.begin(), static_cast<char>('0' + u % 10));
    u /= 10;
  } while (u > 0);
  return (n < 0 ? "-" : "") + digits;
}

std::string fixed(double v, int decimals) {
  std::string s;
  moura::append_fixed(s, v, decimals);
  return s;
}

// Every width of the integer part (the fast path below 10^8, the loop above), both signs, -0, values
// that round up to one more digit (9.9995 at 3 decimals), and the bound where to_chars takes over.
TEST(NumberText, FixedWidthEqualsTheDigitLoop) {
  std::mt19937_64 rng(1222);
  std::uniform_real_distribution<double> mantissa(1, 10);
  std::uniform_int_distribution<int> exponent(-6, 16), sign(0, 1);
  for (int d = 0; d <= 9; ++d) {
    for (int i = 0; i < 20000; ++i) {
      const double v = (sign(rng) ? -1 : 1) * mantissa(rng) * std::pow(10.0, exponent(rng));
      ASSERT_EQ(fixed(v, d), loop_fixed(v, d)) << v << " at " << d;
    }
    for (double e = 1; e < 1e17; e *= 10)
      for (double v : {e, e - 0.5 / kPow10[d], e - 0.4 / kPow10[d], -e, 0.0, -0.0, 1e8 - 1, 99999999.9999})
        ASSERT_EQ(fixed(v, d), loop_fixed(v, d)) << v << " at " << d;
  }
  EXPECT_EQ(fixed(-0.0, 3), "0.000");  // no "-0"
  EXPECT_EQ(fixed(-12.3456, 3), "-12.346");
  EXPECT_EQ(fixed(123456789.5, 1), "123456789.5");  // above 10^8: the loop
}

}  // namespace
