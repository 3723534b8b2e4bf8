// `moura iaga dump`'s line for a conformant IAGA-2002 record, made from the record's text: no number is
// parsed or formatted. For the lines it takes it gives the bytes that formatting the reader's Record gives
// (append_iso8601, then each value as fmt's "{:.2f}" through append_fixed_as_fmt, empty or null for a gap),
// which tests/service/iaga_dump_text_test.cpp checks over seeded lines. A year of minutes is 525,600 such
// lines: formatting their 2.1 M values was most of dump's time (docs/benchmarks.md).
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "intermagnet/iaga2002_text.hpp"

namespace moura::cli {

namespace detail {

static_assert(std::endian::native == std::endian::little, "the masks below are little-endian");

struct Masks {
  std::uint64_t exact = 0, value = 0, digits = 0;
};

// The 32 bytes of a conformant record's start, 8 a word (little-endian): which are exactly what, which
// digits.
constexpr std::array<Masks, 4> record_masks() {
  constexpr std::string_view kLayout = "dddd-dd-dd dd:dd:dd.ddd ddd   ??";
  std::array<Masks, 4> m{};
  for (std::size_t j = 0; j < 32; ++j) {
    const std::uint64_t shift = 8 * (j % 8);
    const char c = kLayout[j];
    if (c == 'd') {
      m[j / 8].digits |= std::uint64_t{0xFF} << shift;
    } else if (c != '?') {
      m[j / 8].exact |= std::uint64_t{0xFF} << shift;
      m[j / 8].value |= std::uint64_t{static_cast<unsigned char>(c)} << shift;
    }
  }
  return m;
}

// DATE TIME DOY and the blanks after it (bytes 0..29): the exact characters (0 elsewhere), which bytes are
// exactly those, which digits.
struct HeadTemplate {
  std::array<char, 32> chars{};  // the exact characters, 0 elsewhere
  std::uint32_t exact = 0, digits = 0;
};
constexpr HeadTemplate head_template() {
  constexpr std::string_view kLayout = "dddd-dd-dd dd:dd:dd.ddd ddd   ";
  HeadTemplate t;
  for (std::size_t j = 0; j < kLayout.size(); ++j) {
    if (kLayout[j] == 'd') {
      t.digits |= std::uint32_t{1} << j;
    } else {
      t.exact |= std::uint32_t{1} << j;
      t.chars[j] = kLayout[j];
    }
  }
  return t;
}

}  // namespace detail

struct RecordText {
  using Masks = detail::Masks;
  static constexpr std::array<Masks, 4> kMasks = detail::record_masks();
  static bool digit(char c) { return static_cast<unsigned>(c - '0') < 10; }
  static constexpr std::uint64_t kZeros = 0x3030303030303030u;
  static bool all_digits(std::uint64_t w) {  // high nibble 3, and still 3 with 6 added
    return (w & 0xF0F0F0F0F0F0F0F0u) == kZeros && ((w + 0x0606060606060606u) & 0xF0F0F0F0F0F0F0F0u) == kZeros;
  }

  bool json = false;
  std::array<std::string, 4> keys;  // JSON: `,"X":` for each element

  // Room a line may need at the output pointer.
  std::size_t room() const {
    std::size_t n = 40 + 4 * 12;
    for (const std::string& k : keys)
      n += k.size();
    return n;
  }

  // The checks of `line` a word at a time: false when the 70 characters at p are not a conformant record;
  // else where each value's text starts (negative: after a '-') and which values are sentinels.
  static bool check_words(const char* p, std::array<int, 4>& start, std::array<bool, 4>& gap) {
    // DATE TIME DOY and the blanks before the values, 8 bytes at a time: the exact characters, then the
    // digits (high nibble 3, and still so with 6 added: no carry leaves a byte whose high nibble was 3).
    for (std::size_t i = 0; i < 4; ++i) {
      std::uint64_t w;
      std::memcpy(&w, p + 8 * i, 8);
      const Masks& m = kMasks[i];
      if ((w & m.exact) != m.value) return false;
      if (!all_digits((w & m.digits) | (kZeros & ~m.digits))) return false;
    }
    if (p[11] > '2' || (p[11] == '2' && p[12] > '3') || p[14] > '5' || p[17] > '5') return false;
    for (std::size_t i = 0; i < 4; ++i) {
      const char* f = p + 30 + 10 * i;
      if (f[7] != '.' || !digit(f[8]) || !digit(f[9])) return false;
      std::uint64_t w;
      std::memcpy(&w, f, 8);
      const std::uint64_t nonblank = (w ^ 0x2020202020202020u) & 0x00FFFFFFFFFFFFFFu;  // bytes 0..6
      if (nonblank == 0) return false;  // no digit before the point
      unsigned k = static_cast<unsigned>(std::countr_zero(nonblank)) / 8;
      const bool neg = f[k] == '-';
      k += neg;
      if (k == 7) return false;
      // Bytes 0..7 with the blanks, the sign and the point as '0's: all digits, or not a value.
      const std::uint64_t below = (std::uint64_t{1} << (8 * k)) - 1;
      const std::uint64_t x = (((w & ~below) | (kZeros & below)) & 0x00FFFFFFFFFFFFFFu) | 0x3000000000000000u;
      if (!all_digits(x)) return false;
      // Leading zeros ("-0003.50" is -3.50): the first byte of 0..5 that is not '0', else the units' digit.
      const std::uint64_t nonzero = (x ^ kZeros) & 0x0000FFFFFFFFFFFFu;
      k = nonzero ? static_cast<unsigned>(std::countr_zero(nonzero)) / 8 : 6;
      start[i] = neg ? -static_cast<int>(k) : static_cast<int>(k);
      // IAGA-2002's sentinels: 99999.00, 88888.00, and 99999.90, 88888.80 (Gap).
      gap[i] = !neg && k == 2 && f[2] >= '8' && f[9] == '0' &&
               ((std::memcmp(f + 2, "99999", 5) == 0 && (f[8] == '0' || f[8] == '9')) ||
                (std::memcmp(f + 2, "88888", 5) == 0 && (f[8] == '0' || f[8] == '8')));
    }
    return true;
  }

#if defined(__SSE2__)
  // check_words with SSE2: DATE TIME DOY and the blanks after it against their template (the exact
  // characters and the digits, 30 bytes in two loads), and the four value fields by each byte's class as a
  // bit of a 40-bit mask (bit j for byte 30 + j, field i in bits 10i..10i+9), as the reader's summing sink
  // tests them: bytes 0..6 of a field blanks, then at most one '-', then digits up to byte 6; byte 7 '.',
  // bytes 8 and 9 digits. The same lines taken, the same starts and gaps
  // (tests/service/iaga_dump_text_test.cpp).
  static constexpr detail::HeadTemplate kHead = detail::head_template();

  [[gnu::always_inline]] static __m128i load(const char* q) {
    return _mm_loadu_si128(reinterpret_cast<const __m128i*>(q));
  }
  [[gnu::always_inline]] static std::uint32_t mask(__m128i x) {
    return static_cast<std::uint32_t>(_mm_movemask_epi8(x));
  }
  [[gnu::always_inline]] static __m128i digits(__m128i x) {  // '0'..'9' moved to -128..-119, all else above
    return _mm_cmplt_epi8(_mm_add_epi8(x, _mm_set1_epi8(static_cast<char>(128 - '0'))),
                          _mm_set1_epi8(static_cast<char>(-128 + 10)));
  }
  // The 40-bit mask of the value fields' bytes from their three loads' (bytes 0..15, 16..31, 24..39).
  [[gnu::always_inline]] static std::uint64_t bits(__m128i a, __m128i b, __m128i c) {
    return static_cast<std::uint64_t>(mask(a)) | static_cast<std::uint64_t>(mask(b)) << 16 |
           static_cast<std::uint64_t>(mask(c) >> 8) << 32;
  }
  [[gnu::always_inline]] static std::uint64_t bits_of(char ch, __m128i a, __m128i b, __m128i c) {
    const __m128i x = _mm_set1_epi8(ch);
    return bits(_mm_cmpeq_epi8(a, x), _mm_cmpeq_epi8(b, x), _mm_cmpeq_epi8(c, x));
  }

  [[gnu::always_inline]] static bool check_sse2(const char* p, std::array<int, 4>& start,
                                                std::array<bool, 4>& gap) {
    const __m128i h0 = load(p), h1 = load(p + 14);  // bytes 0..15 and 14..29
    const std::uint32_t same = mask(_mm_cmpeq_epi8(h0, load(kHead.chars.data()))) |
                               mask(_mm_cmpeq_epi8(h1, load(kHead.chars.data() + 14))) << 14;
    const std::uint32_t digit_head = mask(digits(h0)) | mask(digits(h1)) << 14;
    if ((same & kHead.exact) != kHead.exact || (digit_head & kHead.digits) != kHead.digits) return false;
    if (p[11] > '2' || (p[11] == '2' && p[12] > '3') || p[14] > '5' || p[17] > '5') return false;

    const char* v = p + 30;
    const __m128i a = load(v), b = load(v + 16), c = load(v + 24);
    const std::uint64_t blank = bits_of(' ', a, b, c), minus = bits_of('-', a, b, c),
                        point = bits_of('.', a, b, c), digit = bits(digits(a), digits(b), digits(c));
    if (!iaga::detail::value_fields_conformant(blank, minus, point, digit)) return false;
    const std::uint64_t nonzero_digit = digit & ~bits_of('0', a, b, c);
    const std::uint64_t sentinel =
        iaga::detail::sentinel_value_fields(bits_of('9', a, b, c), bits_of('8', a, b, c));
    for (std::size_t i = 0; i < 4; ++i) {
      const unsigned at = static_cast<unsigned>(10 * i);
      const unsigned first = static_cast<unsigned>(std::countr_zero((~blank >> at) & 0x7F));
      const bool neg = (minus >> (at + first)) & 1;
      // Leading zeros ("-0003.50" is -3.50): the first byte of 0..5 that is a digit not '0', else the units'.
      const int k = std::countr_zero(((nonzero_digit >> at) & 0x3F) | 0x40);
      start[i] = neg ? -k : k;
      if ((sentinel >> at) & 0x4) {
        const char* f = v + at;
        gap[i] = !neg && k == 2 && f[9] == '0' &&
                 ((std::memcmp(f + 2, "99999", 5) == 0 && (f[8] == '0' || f[8] == '9')) ||
                  (std::memcmp(f + 2, "88888", 5) == 0 && (f[8] == '0' || f[8] == '8')));
      }
    }
    return true;
  }
#endif

  // Writes the dump line of `line` (a data line without its line end) at `out` and returns its end, or
  // nullptr when the line is not a conformant record (70 characters at the fixed columns of IAGA-2002, each
  // value "%10.2f", a time of day before 24:00): the caller then formats the reader's Record instead. The
  // line must be one the reader took (its date a calendar date, its values numbers: what the reader checked
  // is not checked again beyond the layout).
  char* line(std::string_view line, char* out) const {
    if (line.size() != 70) return nullptr;
    const char* p = line.data();
    std::array<int, 4> start{};  // where each value's text starts (its sign, or its first digit)
    std::array<bool, 4> gap{};
#if defined(__SSE2__)
    if (!check_sse2(p, start, gap)) return nullptr;
#else
    if (!check_words(p, start, gap)) return nullptr;
#endif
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
      // f[k..10): 4 to 10 characters, as two fixed copies that overlap (no read outside the field).
      const std::size_t len = static_cast<std::size_t>(10 - k);
      if (len <= 8) {
        std::memcpy(o, f + k, 4);
        std::memcpy(o + len - 4, f + 6, 4);
      } else {
        std::memcpy(o, f + k, 8);
        std::memcpy(o + len - 8, f + 2, 8);
      }
      o += len;
    }
    if (json) *o++ = '}';
    *o++ = '\n';
    return o;
  }
};

}  // namespace moura::cli
