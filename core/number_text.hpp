// Fast number formatting for the CSV formats of fusion/ (raw frames, calibrated samples): millions of
// lines, so std::to_chars into the output string, no locale, no allocation beyond the string's growth.
#pragma once

#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <string>

#include <fmt/format.h>

namespace moura {

inline void append_integer(std::string& out, std::int64_t v) {
  std::array<char, 24> buf;
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  out.append(buf.data(), r.ptr);
}

namespace detail {

inline constexpr double kPow10[] = {1, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9};
inline constexpr std::uint64_t kPow10Int[] = {1,      10,      100,      1000,      10000,
                                              100000, 1000000, 10000000, 100000000, 1000000000};

inline char* put_digits(char* p, std::uint64_t v, int width) {  // exactly `width` digits, right to left
  for (int i = width - 1; i >= 0; --i) {
    p[i] = static_cast<char>('0' + v % 10);
    v /= 10;
  }
  return p + width;
}

}  // namespace detail

// Writes v in fixed notation with D (0..9) digits at p (room for 40 characters) and returns the end;
// `trim` drops trailing zeros and a bare point. No "-0". One multiplication, a rounding and integer
// divisions by constants: an order of magnitude faster than to_chars with a precision. Values too
// large for that (|v|·10^D ≥ 9·10^15) go through to_chars' shortest form.
template <int D>
inline char* write_fixed(char* p, double v, bool trim) {
  static_assert(D >= 0 && D <= 9);
  constexpr std::uint64_t kScale = detail::kPow10Int[D];
  const double scaled = v * static_cast<double>(kScale);
  if (!(std::abs(scaled) < 9.0e15)) return std::to_chars(p, p + 40, v).ptr;
  // Round half away from zero, as printf does for the values these formats hold.
  const auto n = static_cast<std::int64_t>(scaled < 0 ? scaled - 0.5 : scaled + 0.5);
  std::uint64_t u = static_cast<std::uint64_t>(n < 0 ? -n : n);
  if (n < 0) *p++ = '-';
  // All digits right to left into a small buffer, two at a time, the point D digits from the end.
  static constexpr char kPairs[] =
      "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
      "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
      "8081828384858687888990919293949596979899";
  // The digits end at tmp + 24 and a fixed 24 bytes are copied (a constant-size copy is a few moves;
  // a variable one is a call): at most 17 characters are digits and the point.
  char tmp[48];
  char* const end = tmp + 24;
  char* q = end;
  if (!trim) {
    // Fixed width after the point (the calibrated CSV): the fraction and an integer part below 10^8
    // as two independent short chains of divisions, the integer part's eight digits written whole
    // (two by two from a split in halves) and its length by comparisons, not a loop a digit pair.
    const std::uint64_t whole = u / kScale;
    if (whole < 100000000) {
      std::uint64_t f = u - whole * kScale;
      for (int i = 1; i <= D; ++i) {
        end[-i] = static_cast<char>('0' + f % 10);
        f /= 10;
      }
      char* const point = end - D - (D > 0 ? 1 : 0);
      if (D > 0) *point = '.';
      const auto x = static_cast<std::uint32_t>(whole);
      const std::uint32_t hi = x / 10000, lo = x % 10000;
      char* const d = point - 8;
      std::memcpy(d, kPairs + 2 * (hi / 100), 2);
      std::memcpy(d + 2, kPairs + 2 * (hi % 100), 2);
      std::memcpy(d + 4, kPairs + 2 * (lo / 100), 2);
      std::memcpy(d + 6, kPairs + 2 * (lo % 100), 2);
      const int digits = 1 + (x >= 10) + (x >= 100) + (x >= 1000) + (x >= 10000) + (x >= 100000) +
                         (x >= 1000000) + (x >= 10000000);
      q = point - digits;
      std::memcpy(p, q, 24);
      return p + (end - q);
    }
  }
  int frac = D;
  int width = D;
  if (trim)
    while (width > 0 && u % 10 == 0 && frac > 0) {
      u /= 10;
      --frac;
      --width;
    }
  for (; frac >= 2; frac -= 2) {
    const auto r = static_cast<unsigned>(u % 100);
    u /= 100;
    q -= 2;
    q[0] = kPairs[2 * r];
    q[1] = kPairs[2 * r + 1];
  }
  if (frac == 1) {
    *--q = static_cast<char>('0' + u % 10);
    u /= 10;
  }
  if (width > 0) *--q = '.';
  while (u >= 100) {
    const auto r = static_cast<unsigned>(u % 100);
    u /= 100;
    q -= 2;
    q[0] = kPairs[2 * r];
    q[1] = kPairs[2 * r + 1];
  }
  if (u >= 10) {
    q -= 2;
    q[0] = kPairs[2 * u];
    q[1] = kPairs[2 * u + 1];
  } else {
    *--q = static_cast<char>('0' + u);
  }
  std::memcpy(p, q, 24);
  return p + (end - q);
}

inline char* write_fixed(char* p, double v, int decimals, bool trim) {
  switch (decimals) {
    case 0:
      return write_fixed<0>(p, v, trim);
    case 1:
      return write_fixed<1>(p, v, trim);
    case 2:
      return write_fixed<2>(p, v, trim);
    case 3:
      return write_fixed<3>(p, v, trim);
    case 4:
      return write_fixed<4>(p, v, trim);
    case 5:
      return write_fixed<5>(p, v, trim);
    case 6:
      return write_fixed<6>(p, v, trim);
    case 7:
      return write_fixed<7>(p, v, trim);
    case 8:
      return write_fixed<8>(p, v, trim);
    default:
      return write_fixed<9>(p, v, trim);
  }
}

// Fixed notation with at most `decimals` (≤ 9) digits after the point, trailing zeros dropped ("12", "0.5").
inline void append_number(std::string& out, double v, int decimals) {
  char buf[48];
  out.append(buf, write_fixed(buf, v, decimals, true));
}

// Fixed notation with exactly `decimals` (≤ 9) digits: the calibrated CSV keeps its columns' widths.
inline void append_fixed(std::string& out, double v, int decimals) {
  char buf[48];
  out.append(buf, write_fixed(buf, v, decimals, false));
}

// The text of fmt's "{:.Nf}" (decimals ≤ 9), with its "-0.00" and its exact rounding, made fast where that
// is provable: when |v| is the double nearest to a decimal of `decimals` digits m / 10^D (every value the
// IAGA-2002 reader parsed is: it divides the integer mantissa by 10^D) and |v| · 10^D < 2^50, the nearest
// D-digit decimal to v is that one (half an ulp is < 10^-D / 8 there), so write_fixed's rounding and fmt's
// agree, and the sign is v's. Anything else (a converted value, a longer number) is formatted by fmt.
// `moura iaga dump` prints 2.1 M values a year: fmt's formatting was a third of its time
// (docs/benchmarks.md). Proven equal to fmt over seeded values in tests/core/number_text_test.cpp.
inline void append_fixed_as_fmt(std::string& out, double v, int decimals) {
  if (decimals >= 0 && decimals <= 9) {
    const double scale = detail::kPow10[decimals];
    const double a = std::abs(v);
    if (a * scale < 1125899906842624.0) {  // 2^50
      const double m = std::nearbyint(a * scale);
      if (m / scale == a) {
        char buf[48];
        char* p = buf;
        if (std::signbit(v)) *p++ = '-';
        out.append(buf, write_fixed(p, a, decimals, false));
        return;
      }
    }
  }
  fmt::format_to(std::back_inserter(out), "{:.{}f}", v, decimals);
}

// Reads a decimal number of the plain form [-]digits[.digits] (at most 19 digits, mantissa ≤ 2^53,
// at most 22 after the point) starting at p, and returns the first character after it; nullptr when
// the text is not of that form (an exponent, "inf", ".5", "5.", too many digits…): the caller then
// asks std::from_chars, which is the definition. For the plain form the result is the same double:
// the mantissa and 10^k are exact doubles and one IEEE division rounds correctly (Clinger's fast
// path), as from_chars does. Several times faster than from_chars on the raw frames' numbers.
inline const char* parse_plain_decimal(const char* p, const char* last, double& out) {
  static constexpr double kExact[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                      1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  const bool negative = p < last && *p == '-';
  if (negative) ++p;
  const char* const first_digit = p;
  std::uint64_t m = 0;
  while (p < last && static_cast<unsigned>(*p - '0') < 10) {
    m = m * 10 + static_cast<unsigned>(*p - '0');
    ++p;
  }
  const auto whole = p - first_digit;
  if (whole == 0 || whole > 19) return nullptr;
  std::ptrdiff_t frac = 0;
  if (p < last && *p == '.') {
    const char* const f0 = ++p;
    while (p < last && static_cast<unsigned>(*p - '0') < 10 && p - first_digit <= 20) {
      m = m * 10 + static_cast<unsigned>(*p - '0');
      ++p;
    }
    frac = p - f0;
    if (frac == 0 || whole + frac > 19) return nullptr;
  }
  if (p < last && (*p == 'e' || *p == 'E' || static_cast<unsigned>(*p - '0') < 10)) return nullptr;
  if (m > (std::uint64_t{1} << 53) || frac > 22) return nullptr;
  const double v = frac ? static_cast<double>(m) / kExact[frac] : static_cast<double>(m);
  out = negative ? -v : v;
  return p;
}

// std::from_chars for a double that also takes one leading '+', as CSV and IAGA writers sometimes
// emit; from_chars itself refuses a '+'. A '+' followed by another sign ("+-5") is not a number.
inline std::from_chars_result from_chars_signed(const char* first, const char* last, double& out) {
  if (first < last && *first == '+') {
    if (last - first < 2 || first[1] == '-' || first[1] == '+') return {first, std::errc::invalid_argument};
    ++first;
  }
  return std::from_chars(first, last, out);
}

inline std::string hex8(std::uint32_t v) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string s(8, '0');
  for (int i = 7; i >= 0; --i) {
    s[static_cast<std::size_t>(i)] = kDigits[v & 0xF];
    v >>= 4;
  }
  return s;
}

}  // namespace moura
