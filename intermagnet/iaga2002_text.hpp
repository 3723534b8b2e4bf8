// Text helpers of the IAGA-2002 units (reader, header, writer, join): blanks, digits, trimming
// and label normalisation. Inline in a header because the reader's hot loop uses them per character.
#pragma once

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

}  // namespace moura::iaga::detail
