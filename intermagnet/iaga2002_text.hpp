// Text helpers of the IAGA-2002 units (reader, header, writer, join): blanks, digits, trimming
// and label normalisation. Inline in a header because the reader's hot loop uses them per character.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "core/text.hpp"

namespace moura::iaga::detail {

inline bool is_blank(char c) {
  return c == ' ' || c == '\t';
}
inline bool is_digit(char c) {
  return c >= '0' && c <= '9';
}

inline std::string_view trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && (is_blank(s[b]) || s[b] == '\0'))
    ++b;
  while (e > b && (is_blank(s[e - 1]) || s[e - 1] == '\0'))
    --e;
  return s.substr(b, e - b);
}

inline std::string_view rtrim(std::string_view s) {
  std::size_t e = s.size();
  while (e > 0 && (is_blank(s[e - 1]) || s[e - 1] == '\0'))
    --e;
  return s.substr(0, e);
}

inline std::string to_upper(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    c = ascii_upper(c);
  return out;
}

// Collapses runs of blanks so that "IAGA  CODE" and "iaga code" compare equal.
inline std::string normalise_label(std::string_view s) {
  std::string out;
  bool blank = false;
  for (char c : trim(s)) {
    if (is_blank(c)) {
      blank = true;
      continue;
    }
    if (blank && !out.empty()) out += ' ';
    blank = false;
    out += ascii_upper(c);
  }
  return out;
}

// The four value fields of a conformant record ("%10.2f" each, bytes 30..69) from their bytes' classes:
// bit j of each mask for byte j of the fields, field i in bits 10i..10i+9. A field is conformant when its
// bytes 0..6 are blanks, then at most one '-', then at least one digit up to byte 6 (no digit followed by
// another class, no blank after another class, no two '-'), byte 7 is '.' and bytes 8, 9 digits. Shared by
// the reader's summing sink and `moura iaga dump`'s text (service/cli/iaga_dump_text.hpp), so that the
// two accept the same fields.
inline constexpr std::uint64_t each_value_field(std::uint64_t f) {
  return f | f << 10 | f << 20 | f << 30;
}
inline constexpr bool value_fields_conformant(std::uint64_t blank, std::uint64_t minus, std::uint64_t point,
                                              std::uint64_t digit) {
  constexpr std::uint64_t whole = each_value_field(0x7F), within = each_value_field(0x3F),
                          need_digit = each_value_field(0x340), need_point = each_value_field(0x80);
  return (digit & need_digit) == need_digit && (point & need_point) == need_point &&
         ((blank | minus | digit) & whole) == whole && (digit & ~(digit >> 1) & within) == 0 &&
         (~blank & (blank >> 1) & within) == 0 && (minus & (minus >> 1) & within) == 0;
}
// The fields whose bytes 2..6 are five 9s or five 8s (a gap sentinel's whole part may be): bit 10i + 2.
inline constexpr std::uint64_t sentinel_value_fields(std::uint64_t nine, std::uint64_t eight) {
  const auto five = [](std::uint64_t m) {
    return m & m >> 1 & m >> 2 & m >> 3 & m >> 4 & each_value_field(0x4);
  };
  return five(nine) | five(eight);
}

}  // namespace moura::iaga::detail
