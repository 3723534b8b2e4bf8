// Fast number formatting for the CSV formats of fusion/ (raw frames, calibrated samples): millions of
// lines, so std::to_chars into the output string, no locale, no allocation beyond the string's growth.
#pragma once

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <string>

namespace moura {

inline void append_integer(std::string& out, std::int64_t v) {
  std::array<char, 24> buf;
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  out.append(buf.data(), r.ptr);
}

// Fixed notation with at most `decimals` digits after the point, trailing zeros dropped ("12", "0.5").
inline void append_number(std::string& out, double v, int decimals) {
  if (v == 0) v = 0;  // no "-0"
  std::array<char, 64> buf;
  auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v, std::chars_format::fixed, decimals);
  if (r.ec != std::errc()) {  // beyond 1e40: never in these formats, but never truncate silently
    r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  } else if (decimals > 0) {
    char* p = r.ptr;
    while (p[-1] == '0') --p;
    if (p[-1] == '.') --p;
    r.ptr = p;
    if (r.ptr - buf.data() == 2 && buf[0] == '-' && buf[1] == '0') {  // "-0.0001" rounded to "-0"
      out += '0';
      return;
    }
  }
  out.append(buf.data(), r.ptr);
}

// Fixed notation with exactly `decimals` digits: the calibrated CSV keeps its columns aligned in width.
inline void append_fixed(std::string& out, double v, int decimals) {
  if (v == 0) v = 0;
  std::array<char, 64> buf;
  auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v, std::chars_format::fixed, decimals);
  if (r.ec != std::errc()) r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  out.append(buf.data(), r.ptr);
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
