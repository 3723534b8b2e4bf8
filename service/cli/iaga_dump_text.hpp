// `moura iaga dump`'s line for a conformant IAGA-2002 record, made from the record's text: no number is
// parsed or formatted. For the lines it takes it gives the bytes that formatting the reader's Record gives
// (append_iso8601, then each value as fmt's "{:.2f}" through append_fixed_as_fmt, empty or null for a gap),
// which tests/service/iaga_dump_text_test.cpp checks over seeded lines. A year of minutes is 525,600 such
// lines: formatting their 2.1 M values was most of dump's time (docs/benchmarks.md).
#pragma once

#include <array>
#include <cstring>
#include <string>
#include <string_view>

namespace moura::cli {

struct RecordText {
  bool json = false;
  std::array<std::string, 4> keys;  // JSON: `,"X":` for each element

  // Room a line may need at the output pointer.
  std::size_t room() const {
    std::size_t n = 40 + 4 * 12;
    for (const std::string& k : keys)
      n += k.size();
    return n;
  }

  // Writes the dump line of `line` (a data line without its line end) at `out` and returns its end, or
  // nullptr when the line is not a conformant record (70 characters at the fixed columns of IAGA-2002, each
  // value "%10.2f", a time of day before 24:00): the caller then formats the reader's Record instead. The
  // line must be one the reader took (its date a calendar date, its values numbers: what the reader checked
  // is not checked again beyond the layout).
  char* line(std::string_view line, char* out) const {
    if (line.size() != 70) return nullptr;
    const char* p = line.data();
    const auto digit = [](char c) { return static_cast<unsigned>(c - '0') < 10; };
    if (p[4] != '-' || p[7] != '-' || p[10] != ' ' || p[13] != ':' || p[16] != ':' || p[19] != '.' ||
        p[23] != ' ' || p[27] != ' ' || p[28] != ' ' || p[29] != ' ')
      return nullptr;
    for (int i : {0, 1, 2, 3, 5, 6, 8, 9, 11, 12, 14, 15, 17, 18, 20, 21, 22, 24, 25, 26})
      if (!digit(p[i])) return nullptr;
    if (p[11] > '2' || (p[11] == '2' && p[12] > '3') || p[14] > '5' || p[17] > '5') return nullptr;
    // Check the four values before writing anything.
    std::array<int, 4> start{};  // where each value's text starts (its sign, or its first digit)
    std::array<bool, 4> gap{};
    for (std::size_t i = 0; i < 4; ++i) {
      const char* f = p + 30 + 10 * i;
      if (f[7] != '.' || !digit(f[8]) || !digit(f[9])) return nullptr;
      int k = 0;
      while (k < 7 && f[k] == ' ')
        ++k;
      const bool neg = k < 7 && f[k] == '-';
      if (neg) ++k;
      if (k == 7) return nullptr;
      for (int j = k; j < 7; ++j)
        if (!digit(f[j])) return nullptr;
      while (k < 6 && f[k] == '0')  // leading zeros: "-0003.50" is -3.50
        ++k;
      start[i] = neg ? -k : k;
      // IAGA-2002's sentinels: 99999.00, 88888.00, and 99999.90, 88888.80 (Gap).
      gap[i] = !neg && k == 2 &&
               ((std::memcmp(f + 2, "99999.", 6) == 0 && f[9] == '0' && (f[8] == '0' || f[8] == '9')) ||
                (std::memcmp(f + 2, "88888.", 6) == 0 && f[9] == '0' && (f[8] == '0' || f[8] == '8')));
    }
    char* o = out;
    if (json) {
      std::memcpy(o, "{\"time\":\"", 9);
      o += 9;
    }
    std::memcpy(o, p, 19);  // YYYY-MM-DD HH:MM:SS
    o[10] = 'T';
    o += 19;
    if (p[20] != '0' || p[21] != '0' || p[22] != '0') {
      *o++ = '.';
      std::memcpy(o, p + 20, 3);
      o += 3;
    }
    *o++ = 'Z';
    if (json) *o++ = '"';
    for (std::size_t i = 0; i < 4; ++i) {
      if (json) {
        std::memcpy(o, keys[i].data(), keys[i].size());
        o += keys[i].size();
      } else {
        *o++ = ',';
      }
      if (gap[i]) {
        if (json) {
          std::memcpy(o, "null", 4);
          o += 4;
        }
        continue;
      }
      const char* f = p + 30 + 10 * i;
      int k = start[i];
      if (k < 0) {
        *o++ = '-';
        k = -k;
      }
      std::memcpy(o, f + k, static_cast<std::size_t>(10 - k));
      o += 10 - k;
    }
    if (json) *o++ = '}';
    *o++ = '\n';
    return o;
  }
};

}  // namespace moura::cli
