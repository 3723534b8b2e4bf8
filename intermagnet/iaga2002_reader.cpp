// IAGA-2002 reader: the streaming parser (header block, column line, data records) and its
// entry points read_stream, parse_text and read_file.
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

#include <fmt/format.h>

#include "intermagnet/iaga2002.hpp"
#include "intermagnet/iaga2002_text.hpp"

namespace moura::iaga {

using namespace detail;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kBatch = 1024;  // records a sink is given at a time (48 kB: in the cache with a chunk)

constexpr std::array<double, 19> kPow10 = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8, 1e9,
                                           1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18};

// The labels of IAGA-2002's header block (the twelve mandatory ones and Publication Date).
constexpr std::array<std::string_view, 13> kKnownLabels = {
    "Format",           "Source of Data",     "Station Name",
    "IAGA Code",        "Geodetic Latitude",  "Geodetic Longitude",
    "Elevation",        "Reported",           "Sensor Orientation",
    "Digital Sampling", "Data Interval Type", "Data Type",
    "Publication Date"};

struct Number {
  double value = 0;
  int decimals = 0;
  const char* end = nullptr;
};

// Parses a plain decimal number ([+-]digits[.digits]) starting at p. Returns nullptr in `end`
// when there is none. Up to 15 significant digits the result is exact: an integer mantissa
// divided by an exact power of ten is correctly rounded, as from_chars would give, and faster.
Number parse_number(const char* p, const char* e) {
  Number n;
  const char* start = p;
  bool neg = false;
  if (p < e && (*p == '-' || *p == '+')) {
    neg = *p == '-';
    ++p;
  }
  std::uint64_t m = 0;
  int digits = 0;
  while (p < e && is_digit(*p)) {
    m = m * 10 + static_cast<unsigned>(*p - '0');
    ++digits;
    ++p;
  }
  if (p < e && *p == '.') {
    ++p;
    while (p < e && is_digit(*p)) {
      m = m * 10 + static_cast<unsigned>(*p - '0');
      ++digits;
      ++n.decimals;
      ++p;
    }
  }
  if (digits == 0 || digits > 18) {
    if (digits == 0) return n;
    // Long mantissas: leave the rounding to the standard library.
    double v = 0;
    auto r = std::from_chars(start + (*start == '+' ? 1 : 0), p, v);
    if (r.ec != std::errc()) return n;
    n.value = v;
    n.end = p;
    return n;
  }
  double v = static_cast<double>(m);
  if (digits > 15) {
    auto r = std::from_chars(start + (*start == '+' ? 1 : 0), p, v);
    if (r.ec != std::errc()) return n;
    n.value = v;
    n.end = p;
    return n;
  }
  v /= kPow10[static_cast<std::size_t>(n.decimals)];
  n.value = neg ? -v : v;
  n.end = p;
  return n;
}

[[gnu::always_inline]] inline bool two_digits(const char* p, int& out) {
  if (!is_digit(p[0]) || !is_digit(p[1])) return false;
  out = (p[0] - '0') * 10 + (p[1] - '0');
  return true;
}

// Parses the elements of a `Reported` value: single letters, with "NUL" taken whole.
std::vector<std::string> split_reported(std::string_view reported) {
  std::vector<std::string> out;
  std::string r = to_upper(trim(reported));
  for (std::size_t i = 0; i < r.size();) {
    if (r.compare(i, 3, "NUL") == 0) {
      out.emplace_back("NUL");
      i += 3;
    } else if (is_blank(r[i])) {
      ++i;
    } else {
      out.emplace_back(1, r[i]);
      ++i;
    }
  }
  return out;
}

// The memory a read works in: the record batch and the read buffer. A year of day files is 365 reads,
// and memory allocated afresh for each was faulted in (and given back) for each, page by page, which cost
// more than the parse of a day: so each thread keeps one Scratch and lends it to its reads in turn. A
// read that finds it lent (a sink that reads another file) has its own.
constexpr std::size_t kChunk = 128 << 10;  // a read(2) of this size: the buffer stays in the core's cache

struct Scratch {
  std::vector<Record> batch;  // kBatch records once lent (filled once per thread, then reused)
  std::unique_ptr<char[]> buf;
  bool lent = false;
};

class ScratchLease {
 public:
  ScratchLease() : s_(thread_scratch().lent ? own_ : thread_scratch()) {
    s_.lent = true;
    if (s_.batch.size() != kBatch) s_.batch.resize(kBatch);
    if (!s_.buf) s_.buf = std::make_unique_for_overwrite<char[]>(kChunk + 4096);
  }
  ~ScratchLease() { s_.lent = false; }
  ScratchLease(const ScratchLease&) = delete;
  ScratchLease& operator=(const ScratchLease&) = delete;
  Scratch& operator*() { return s_; }

 private:
  static Scratch& thread_scratch() {
    thread_local Scratch s;
    return s;
  }
  Scratch own_;
  Scratch& s_;
};

}  // namespace

// What a part of a text needs of its head (parse_head): the header and how its records are laid out.
struct detail::HeadState {
  std::string name;
  Header header;
  int element_count = 4;
  bool standard_layout = false;
  std::size_t lines = 0;
};

namespace {

class Parser {
 public:
  Parser(const std::string& name, const Sink& sink, const ReadOptions& options, std::vector<Record>& batch)
      : name_(name), sink_(sink), options_(options), batch_(batch.data()) {}

  // A parser for a part of a text after its head: in the data records, any time after the first.
  Parser(const detail::HeadState& head, const Sink& sink, const ReadOptions& options,
         std::vector<Record>& batch)
      : name_(head.name),
        sink_(sink),
        options_(options),
        header_(head.header),
        in_header_(false),
        element_count_(head.element_count),
        lines_(head.lines),
        batch_(batch.data()),
        have_last_(true),
        standard_layout_(head.standard_layout),
        last_time_(std::numeric_limits<TimeNs>::min()) {}

  detail::HeadState head_state() const { return {name_, header_, element_count_, standard_layout_, lines_}; }
  bool have_record() const { return have_last_; }
  bool clean() const { return !result_.error && result_.skipped.empty(); }
  std::size_t records() const { return records_; }
  TimeNs first_time() const { return first_time_; }
  TimeNs last_time() const { return last_time_; }
  void flush_records() { flush(); }

  // Returns false to stop (a fatal error).
  bool line(std::string_view raw, std::size_t lineno) {
    ++lines_;
    bool had_cr = false;
    if (!raw.empty() && raw.back() == '\r') {
      raw.remove_suffix(1);
      had_cr = true;
    }
    if (lines_ == 1) header_.line_ending = had_cr ? LineEnding::crlf : LineEnding::lf;
    if (in_header_) return header_line(raw, lineno);
    return data_line(raw, lineno);
  }

  bool data_line(std::string_view raw, std::size_t lineno) {
    // Hot path: a data record starts with a digit.
    if (!raw.empty() && is_digit(raw[0])) return record(raw, lineno);
    const std::string_view t = trim(raw);
    if (t.empty()) return true;  // blank lines (trailing ones, mostly)
    if (is_digit(t[0])) return record(t, lineno, static_cast<std::size_t>(t.data() - raw.data()));
    return fail(lineno, 1, "", "a header or comment line among the data records (two files joined?)");
  }

  ReadResult finish(bool had_final_newline) {
    header_.final_newline = had_final_newline;
    if (!result_.error) {
      if (lines_ == 0) {
        fail(0, 0, "", "empty file, not IAGA-2002");
      } else if (in_header_) {
        fail(lines_, 0, "", "no column header line (DATE TIME DOY ...) and no data records");
      }
    }
    flush();
    result_.final_newline = had_final_newline;
    return std::move(result_);
  }

 private:
  bool fail(std::size_t lineno, std::size_t column, std::string field, std::string reason) {
    result_.error = Error{name_, lineno, column, std::move(field), std::move(reason)};
    return false;
  }

  // A bad data line: fatal, or skipped and reported with --skip-bad.
  bool bad_record(std::size_t lineno, std::size_t column, std::string field, std::string reason) {
    if (!options_.skip_bad) return fail(lineno, column, std::move(field), std::move(reason));
    result_.skipped.push_back(Error{name_, lineno, column, std::move(field), std::move(reason)});
    return true;
  }

  bool header_line(std::string_view raw, std::size_t lineno) {
    const std::string_view t = trim(raw);
    if (t.empty()) return true;
    if (t[0] == '#') {
      std::string_view text = raw.substr(static_cast<std::size_t>(t.data() - raw.data()) + 1);
      text = rtrim(text);
      if (!text.empty() && text.back() == '|') text = rtrim(text.substr(0, text.size() - 1));
      header_.lines.push_back({HeaderLine::Kind::comment, {}, std::string(text)});
      return true;
    }
    if (istarts_with(t, "DATE") && (t.size() == 4 || is_blank(t[4]))) return column_line(raw, lineno);
    if (is_digit(t[0])) {
      // Data without a column line: unambiguous only when `Reported` names the elements.
      const auto elements = split_reported(header_.field("Reported"));
      if (elements.size() < 3 || elements.size() > 4)
        return fail(lineno, 1, "", "data record before the column header line (DATE TIME DOY ...)");
      for (std::size_t i = 0; i < elements.size(); ++i) {
        header_.elements[i] = elements[i];
        header_.columns[i] = header_.iaga_code() + elements[i];
      }
      element_count_ = static_cast<int>(elements.size());
      if (!end_header(lineno)) return false;
      return data_line(raw, lineno);
    }
    return header_field(raw, t, lineno);
  }

  bool header_field(std::string_view raw, std::string_view t, std::size_t lineno) {
    HeaderLine h;
    if (raw.size() >= 70 && raw[0] == ' ' && raw[69] == '|') {
      h.label = std::string(trim(raw.substr(1, 23)));
      h.text = std::string(trim(raw.substr(24, 45)));
      if (raw.size() > 70 && !trim(raw.substr(70)).empty())
        return fail(lineno, 71, h.label, "text after the closing '|' of a header line");
    } else {
      std::string_view body = t;
      if (!body.empty() && body.back() == '|') body = rtrim(body.substr(0, body.size() - 1));
      bool known = false;
      for (std::string_view label : kKnownLabels) {
        // A known label, written in any case, possibly with its blanks doubled.
        std::size_t i = 0, j = 0;
        while (i < body.size() && j < label.size()) {
          if (is_blank(label[j])) {
            if (!is_blank(body[i])) break;
            while (i < body.size() && is_blank(body[i]))
              ++i;
            ++j;
          } else if (ascii_upper(body[i]) == ascii_upper(label[j])) {
            ++i;
            ++j;
          } else {
            break;
          }
        }
        if (j == label.size() && (i == body.size() || is_blank(body[i]))) {
          h.label = std::string(body.substr(0, i));
          h.text = std::string(trim(body.substr(i)));
          known = true;
          break;
        }
      }
      if (!known) {
        if (raw[0] != ' ')
          return fail(lineno, 1, "",
                      fmt::format("not an IAGA-2002 header line: '{}'", std::string(t.substr(0, 40))));
        const std::size_t gap = body.find("  ");
        h.label = std::string(trim(body.substr(0, gap)));
        h.text = gap == std::string_view::npos ? std::string() : std::string(trim(body.substr(gap)));
      }
    }
    if (iequals(normalise_label(h.label), "FORMAT") && !h.text.empty() &&
        !istarts_with(h.text, "IAGA-2002") && !istarts_with(h.text, "IAGA2002"))
      return fail(lineno, 25, "Format", fmt::format("format is '{}', not IAGA-2002", h.text));
    header_.lines.push_back(std::move(h));
    return true;
  }

  // A blank IAGA CODE header: the code is still unambiguous when every column is the same prefix
  // followed by an element letter (ESKX ESKY ESKZ ESKF), so take it from there.
  static std::string code_from_columns(const std::vector<std::string_view>& tokens, std::size_t n) {
    static constexpr std::string_view kElements[] = {"X", "Y", "Z", "F", "H", "D", "E",
                                                     "I", "G", "S", "U", "V", "W", "NUL"};
    std::string prefix;
    for (std::size_t i = 0; i < n; ++i) {
      const std::string name = to_upper(tokens[3 + i]);
      bool matched = false;
      for (std::string_view e : kElements) {
        if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0) {
          const std::string p = name.substr(0, name.size() - e.size());
          if (i == 0 || p == prefix) {
            prefix = p;
            matched = true;
            break;
          }
        }
      }
      if (!matched) return {};
    }
    return prefix;
  }

  bool column_line(std::string_view raw, std::size_t lineno) {
    std::string_view body = rtrim(raw);
    if (!body.empty() && body.back() == '|') body = rtrim(body.substr(0, body.size() - 1));
    header_.column_line = std::string(rtrim(raw));
    std::vector<std::string_view> tokens;
    for (std::size_t i = 0; i < body.size();) {
      while (i < body.size() && (is_blank(body[i]) || body[i] == '\0'))
        ++i;
      const std::size_t b = i;
      while (i < body.size() && !is_blank(body[i]) && body[i] != '\0')
        ++i;
      if (i > b) tokens.push_back(body.substr(b, i - b));
    }
    if (tokens.size() < 3 || !iequals(tokens[1], "TIME") || !iequals(tokens[2], "DOY"))
      return fail(lineno, 1, "column header", "expected 'DATE TIME DOY' and the element columns");
    const std::size_t n = tokens.size() - 3;
    if (n < 3 || n > 4)
      return fail(lineno, 1, "column header",
                  fmt::format("{} element columns; IAGA-2002 has four (three where NUL is omitted)", n));
    std::string code = to_upper(header_.iaga_code());
    if (code.empty()) code = code_from_columns(tokens, n);
    for (std::size_t i = 0; i < n; ++i) {
      header_.columns[i] = std::string(tokens[3 + i]);
      std::string name = to_upper(tokens[3 + i]);
      if (!code.empty() && name.size() > code.size() && name.compare(0, code.size(), code) == 0)
        name = name.substr(code.size());
      header_.elements[i] = name;
    }
    element_count_ = static_cast<int>(n);
    return end_header(lineno);
  }

  bool end_header(std::size_t /*lineno*/) {
    in_header_ = false;
    header_.layout.columns = static_cast<std::uint8_t>(element_count_);
    return true;
  }

  void flush() {
    if (batched_ != 0) {
      if (sink_.summary)
        sink_.summary->add(std::span<const Record>(batch_, batched_));
      else if (sink_.on_records)
        sink_.on_records(std::span<const Record>(batch_, batched_));
    }
    batched_ = 0;
  }

  [[gnu::always_inline]] void push(const Record& r) {
    if (records_++ == 0) first_time_ = r.time;
    batch_[batched_++] = r;
    if (batched_ == kBatch) flush();
  }

  // The conformant record, 70 characters at fixed columns, each value "%10.2f": parsed without
  // scanning. Anything else (and every error) goes to `record`, which gives the same values for
  // the lines this accepts; this only makes the common case fast.
  // Eight bytes as a little-endian word, and the test that every byte of `w` is a decimal digit: its high
  // nibble 3, and still 3 with 6 added (no carry leaves a byte whose high nibble is 3).
  static_assert(std::endian::native == std::endian::little, "the words below are little-endian");
  static std::uint64_t word(const char* p) {
    std::uint64_t w;
    std::memcpy(&w, p, 8);
    return w;
  }
  static bool all_digits(std::uint64_t w) {
    return (w & 0xF0F0F0F0F0F0F0F0u) == 0x3030303030303030u &&
           ((w + 0x0606060606060606u) & 0xF0F0F0F0F0F0F0F0u) == 0x3030303030303030u;
  }
  // The number of eight digit characters, the first the most significant (SWAR: pairs, fours, eight).
  static std::uint64_t eight_digits(std::uint64_t w) {
    w -= 0x3030303030303030u;
    w = (w * 10 + (w >> 8)) & 0x00FF00FF00FF00FFu;
    w = (w * 100 + (w >> 16)) & 0x0000FFFF0000FFFFu;
    return (w * 10000 + (w >> 32)) & 0xFFFFFFFFu;
  }

  // What a word of eight characters must be: `layout` says, per character, 'd' a digit, '?' anything, else
  // that character.
  struct WordLayout {
    std::uint64_t exact = 0, value = 0, digits = 0;
    bool matches(std::uint64_t w) const {
      return (w & exact) == value && all_digits((w & digits) | (0x3030303030303030u & ~digits));
    }
  };
  static constexpr WordLayout word_layout(std::string_view layout) {
    WordLayout l;
    for (std::size_t j = 0; j < 8; ++j) {
      const std::uint64_t byte = std::uint64_t{0xFF} << (8 * j);
      if (layout[j] == 'd') {
        l.digits |= byte;
      } else if (layout[j] != '?') {
        l.exact |= byte;
        l.value |= std::uint64_t{static_cast<unsigned char>(layout[j])} << (8 * j);
      }
    }
    return l;
  }

  // Whether f is a "%10.2f" field: 10 characters, right-aligned, two decimals: blanks, an optional '-', at
  // least one digit, '.', two digits. `digits`: bytes 0..7 as one word, the blanks and the sign made '0's and
  // the point shifted out (the whole part's seven characters in bytes 1..7, a '0' in byte 0).
  static bool fixed_field(const char* f, std::uint64_t& digits, bool& negative) {
    if (f[7] != '.') return false;
    const unsigned d8 = static_cast<unsigned>(f[8] - '0'), d9 = static_cast<unsigned>(f[9] - '0');
    if (d8 > 9 || d9 > 9) return false;
    const std::uint64_t w = word(f);
    const std::uint64_t nonblank = (w ^ 0x2020202020202020u) & 0x00FFFFFFFFFFFFFFu;  // bytes 0..6
    if (nonblank == 0) return false;                                                 // no digit
    unsigned k = static_cast<unsigned>(std::countr_zero(nonblank)) / 8;
    const bool neg = f[k] == '-';
    k += neg;
    if (k == 7) return false;                                       // no digit before the point
    const std::uint64_t below = (std::uint64_t{1} << (8 * k)) - 1;  // the bytes before the first digit
    digits = ((w & ~below) | (0x3030303030303030u & below)) << 8 | 0x30u;
    if (!all_digits(digits)) return false;
    negative = neg;
    return true;
  }

  // The field's value in hundredths, from fixed_field's `digits`.
  static std::int64_t fixed_hundredths(const char* f, std::uint64_t digits) {
    return static_cast<std::int64_t>(eight_digits(digits) * 100 + static_cast<unsigned>(f[8] - '0') * 10 +
                                     static_cast<unsigned>(f[9] - '0'));
  }

  static bool fixed_mantissa(const char* f, std::int64_t& mantissa, bool& negative) {
    std::uint64_t digits;
    if (!fixed_field(f, digits, negative)) return false;
    mantissa = fixed_hundredths(f, digits);
    return true;
  }

  // The value of a mantissa of hundredths: m / 100 correctly rounded (an exact division), NaN for a gap.
  static void fixed_value(std::int64_t m, bool neg, double v, double& value, Gap& gap) {
    gap = m >= 8888800 ? classify_sentinel(neg ? -v : v) : Gap::present;
    value = gap == Gap::present ? (neg ? -v : v) : kNaN;
  }

  // The date, time and DOY of a conformant record (bytes 0..29), its time; false when they are not at
  // their columns, or a new day (the general path caches it), or not a time of the day.
  bool fixed_time(const char* p, TimeNs& time) const {
#if defined(__SSE2__)
    // Bytes 0..15 and 14..29 against the cached day's record (date, punctuation and DOY, day_template) and
    // the digits of the time of day, a bit a byte: the same test as the words below.
    const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p)),
                  b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 14));
    const auto mask = [](__m128i x) { return static_cast<std::uint32_t>(_mm_movemask_epi8(x)); };
    const auto digits = [](__m128i x) {
      return _mm_cmplt_epi8(_mm_add_epi8(x, _mm_set1_epi8(static_cast<char>(128 - '0'))),
                            _mm_set1_epi8(static_cast<char>(-128 + 10)));
    };
    const std::uint32_t same =
        mask(_mm_cmpeq_epi8(a, _mm_load_si128(reinterpret_cast<const __m128i*>(day_template_.data())))) |
        mask(_mm_cmpeq_epi8(b, _mm_load_si128(reinterpret_cast<const __m128i*>(day_template_.data() + 16))))
            << 14;
    const std::uint32_t digit = mask(digits(a)) | mask(digits(b)) << 14;
    constexpr std::uint32_t kExact = 0x3F8927FFu,
                            kDigits = 0x76D800u;  // bytes 0..10, 13, 16, 19, 23..29; the rest
    if ((same & kExact) != kExact || (digit & kDigits) != kDigits) return false;
    const int hh = (p[11] - '0') * 10 + (p[12] - '0'), mm = (p[14] - '0') * 10 + (p[15] - '0'),
              ss = (p[17] - '0') * 10 + (p[18] - '0');
    const int ms = (p[20] - '0') * 100 + (p[21] - '0') * 10 + (p[22] - '0');
    if (hh > 23 || mm > 59 || ss > 59) return false;
#else
    if (std::memcmp(p, cached_date_, 10) != 0) return false;
    // " HH:MM:SS.mmm DDD   " in bytes 10..29, as three words: the punctuation, then the digits.
    static constexpr WordLayout kA = word_layout("?? dd:dd"), kB = word_layout(":dd.ddd "),
                                kC = word_layout("??ddd   ");
    if (!kA.matches(word(p + 8)) || !kB.matches(word(p + 16)) || !kC.matches(word(p + 22))) return false;
    const int hh = (p[11] - '0') * 10 + (p[12] - '0'), mm = (p[14] - '0') * 10 + (p[15] - '0'),
              ss = (p[17] - '0') * 10 + (p[18] - '0');
    const int ms = (p[20] - '0') * 100 + (p[21] - '0') * 10 + (p[22] - '0');
    const int doy = (p[24] - '0') * 100 + (p[25] - '0') * 10 + (p[26] - '0');
    if (hh > 23 || mm > 59 || ss > 59 || doy != cached_doy_) return false;
#endif
    time = cached_days_ * kNsPerDay + (static_cast<TimeNs>(hh) * 3600 + mm * 60 + ss) * kNsPerSecond +
           static_cast<TimeNs>(ms) * 1'000'000;
    return true;
  }

  // What bytes 0..29 of the cached day's conformant records are, "YYYY-MM-DD ??:??:??.??? DDD   " ('?' the
  // time of day, not compared), as bytes 0..15 and 14..29: fixed_time's template.
  void make_day_template() {
    std::array<char, 30> r{};
    std::memcpy(r.data(), cached_date_, 10);
    const std::string rest = fmt::format(" ??:??:??.??? {:03d}   ", cached_doy_);
    std::memcpy(r.data() + 10, rest.data(), std::min<std::size_t>(rest.size(), 20));
    std::memcpy(day_template_.data(), r.data(), 16);
    std::memcpy(day_template_.data() + 16, r.data() + 14, 16);
  }

  bool record_fixed(std::string_view line) {
    if (line.size() != 70) return false;
    const char* p = line.data();
    TimeNs time;
    if (!fixed_time(p, time)) return false;
    std::array<std::int64_t, 4> m;
    std::array<bool, 4> neg;
    for (std::size_t i = 0; i < 4; ++i)
      if (!fixed_mantissa(p + 30 + 10 * i, m[i], neg[i])) return false;
        // The four divisions by 100 two at a time (SSE2: each lane an IEEE division, correctly rounded as one
        // divsd): the division was the parse's largest cost.
#if defined(__SSE2__)
    const __m128d hundred = _mm_set1_pd(100.0);
    alignas(16) std::array<double, 4> v;
    _mm_store_pd(v.data(),
                 _mm_div_pd(_mm_set_pd(static_cast<double>(m[1]), static_cast<double>(m[0])), hundred));
    _mm_store_pd(v.data() + 2,
                 _mm_div_pd(_mm_set_pd(static_cast<double>(m[3]), static_cast<double>(m[2])), hundred));
#else  // the same IEEE divisions one at a time
    std::array<double, 4> v;
    for (std::size_t i = 0; i < 4; ++i)
      v[i] = static_cast<double>(m[i]) / 100.0;
#endif
    Record r;
    for (std::size_t i = 0; i < 4; ++i)
      fixed_value(m[i], neg[i], v[i], r.value[i], r.gap[i]);
    r.time = time;
    if (r.time <= last_time_) return false;  // the general path says why
    last_time_ = r.time;
    push(r);
    return true;
  }

  // Which gap a mantissa of hundredths is: the one fixed_value finds from m / 100 (a sentinel is a
  // non-negative m of exactly 9999900, 8888800, 9999990 or 8888880: m / 100 is then the sentinel's double,
  // and no other m of hundredths is, the doubles near 1e5 lying 1.5e-11 apart).
  static Gap fixed_gap(std::int64_t m, bool neg) {
    if (neg || m < 8888800) return Gap::present;  // the common case first
    switch (m) {
      case 9999900:
        return Gap::missing;
      case 8888800:
        return Gap::not_recorded;
      case 9999990:
        return Gap::missing_tenths;
      case 8888880:
        return Gap::not_recorded_tenths;
      default:
        return Gap::present;
    }
  }

  // A sentinel's whole part ends in 99999 or 88888 (bytes 2..6 of its field, leading zeros or not): only
  // then is a value worked out, to see which gap it is.
  static bool maybe_sentinel(const char* f) {
    const std::uint64_t last5 = (word(f) >> 16) & 0xFFFFFFFFFFu;
    return last5 == 0x3939393939u || last5 == 0x3838383838u;
  }

#if defined(__SSE2__)
  // fixed_field's test of the four value fields at once (v: bytes 30..69 of the record), and their gaps.
  // Each byte's class (blank, '-', digit, '.', '9', '8') as a bit of a 40-bit mask, bit j for byte j of v,
  // field i in bits 10i..10i+9; a field is "%10.2f" when its bytes 0..6 are blanks, then at most one '-',
  // then at least one digit up to byte 6 (no digit followed by another class, no blank after another class,
  // no two '-'), byte 7 is '.' and bytes 8, 9 digits: what fixed_field accepts.
  static bool fixed_fields_sse2(const char* v, std::array<Gap, 4>& gap) {
    const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(v)),
                  b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(v + 16)),
                  c = _mm_loadu_si128(reinterpret_cast<const __m128i*>(v + 24));  // bytes 24..39
    const auto bits = [&](auto cls) {
      return static_cast<std::uint64_t>(static_cast<unsigned>(_mm_movemask_epi8(cls(a)))) |
             static_cast<std::uint64_t>(static_cast<unsigned>(_mm_movemask_epi8(cls(b)))) << 16 |
             static_cast<std::uint64_t>(static_cast<unsigned>(_mm_movemask_epi8(cls(c))) >> 8) << 32;
    };
    const auto is = [](char ch) { return [ch](__m128i x) { return _mm_cmpeq_epi8(x, _mm_set1_epi8(ch)); }; };
    const std::uint64_t blank = bits(is(' ')), minus = bits(is('-')), point = bits(is('.'));
    const std::uint64_t digit = bits([](__m128i x) {  // '0'..'9' moved to -128..-119, all else above
      return _mm_cmplt_epi8(_mm_add_epi8(x, _mm_set1_epi8(static_cast<char>(128 - '0'))),
                            _mm_set1_epi8(static_cast<char>(-128 + 10)));
    });
    if (!value_fields_conformant(blank, minus, point, digit)) return false;
    if (sentinel_value_fields(bits(is('9')), bits(is('8'))) == 0)
      return true;  // no sentinel: all present (gap's default)
    for (std::size_t i = 0; i < 4; ++i) {
      const char* f = v + 10 * i;
      std::uint64_t digits;
      bool neg;
      if (maybe_sentinel(f) && fixed_field(f, digits, neg) && !neg)
        gap[i] = fixed_gap(fixed_hundredths(f, digits), false);
    }
    return true;
  }
#endif

  // record_fixed for a sink that sums (Sink::summary): the same lines taken, no Record made, no value
  // converted. The records batched before it (from the general path) are summed first, to keep the order.
  bool record_fixed_summary(std::string_view line) {
    if (line.size() != 70) return false;
    const char* p = line.data();
    TimeNs time;
    if (!fixed_time(p, time)) return false;
    std::array<Gap, 4> gap{};
#if defined(__SSE2__)
    if (!fixed_fields_sse2(p + 30, gap)) return false;
#else
    for (std::size_t i = 0; i < 4; ++i) {
      const char* f = p + 30 + 10 * i;
      std::uint64_t digits;
      bool neg;
      if (!fixed_field(f, digits, neg)) return false;
      gap[i] = maybe_sentinel(f) && !neg ? fixed_gap(fixed_hundredths(f, digits), false) : Gap::present;
    }
#endif
    if (time <= last_time_) return false;  // the general path says why
    last_time_ = time;
    if (batched_ != 0) flush();
    if (records_++ == 0) first_time_ = time;
    sink_.summary->add(time, gap);
    return true;
  }

  bool record(std::string_view line, std::size_t lineno, std::size_t col0 = 0) {
    const char* const b = line.data();
    const char* p = b;
    const char* const e = b + line.size();
    auto col = [&](const char* q) { return col0 + static_cast<std::size_t>(q - b) + 1; };

    // DATE: YYYY-MM-DD
    if (e - p < 10 || p[4] != '-' || p[7] != '-')
      return bad_record(lineno, col(p), "DATE", "expected a date YYYY-MM-DD");
    if (std::memcmp(p, cached_date_, 10) != 0) {
      int y = 0, mo = 0, d = 0;
      for (int i = 0; i < 4; ++i) {
        if (!is_digit(p[i])) return bad_record(lineno, col(p), "DATE", "expected a date YYYY-MM-DD");
        y = y * 10 + (p[i] - '0');
      }
      if (!two_digits(p + 5, mo) || !two_digits(p + 8, d))
        return bad_record(lineno, col(p), "DATE", "expected a date YYYY-MM-DD");
      const auto days = days_from_civil({y, static_cast<unsigned>(mo), static_cast<unsigned>(d)});
      if (!days)
        return bad_record(lineno, col(p), "DATE",
                          fmt::format("{} is not a calendar date", std::string_view(p, 10)));
      if (!representable_day(*days))
        return bad_record(
            lineno, col(p), "DATE",
            fmt::format("{} is outside the years 1678-2261 that moura represents", std::string_view(p, 10)));
      std::memcpy(cached_date_, p, 10);
      cached_days_ = *days;
      cached_doy_ = static_cast<int>(day_of_year({y, static_cast<unsigned>(mo), static_cast<unsigned>(d)}));
      make_day_template();
    }
    p += 10;
    if (p == e || !is_blank(*p)) return bad_record(lineno, col(p), "TIME", "expected a blank after the date");
    while (p < e && is_blank(*p))
      ++p;

    // TIME: HH:MM:SS[.fff]
    const char* tstart = p;
    int hh = 0, mm = 0, ss = 0;
    if (e - p < 8 || !two_digits(p, hh) || p[2] != ':' || !two_digits(p + 3, mm) || p[5] != ':' ||
        !two_digits(p + 6, ss))
      return bad_record(lineno, col(tstart), "TIME", "expected a time HH:MM:SS.sss");
    p += 8;
    TimeNs frac = 0;
    if (p < e && *p == '.') {
      ++p;
      int n = 0;
      while (p < e && is_digit(*p)) {
        if (n < 9) {
          frac = frac * 10 + (*p - '0');
          ++n;
        }
        ++p;
      }
      for (; n < 9; ++n)
        frac *= 10;
    }
    if (hh > 24 || mm > 59 || ss > 59 || (hh == 24 && (mm != 0 || ss != 0 || frac != 0)))
      return bad_record(lineno, col(tstart), "TIME",
                        fmt::format("{} is not a time of day",
                                    std::string_view(tstart, static_cast<std::size_t>(p - tstart))));
    if (p < e && !is_blank(*p)) return bad_record(lineno, col(p), "TIME", "expected a time HH:MM:SS.sss");
    while (p < e && is_blank(*p))
      ++p;

    // DOY
    const char* dstart = p;
    int doy = 0;
    while (p < e && is_digit(*p) && p - dstart < 4)
      doy = doy * 10 + (*p++ - '0');
    if (p == dstart || (p < e && !is_blank(*p)))
      return bad_record(lineno, col(dstart), "DOY", "expected the day of the year");
    if (doy != cached_doy_)
      return bad_record(lineno, col(dstart), "DOY",
                        fmt::format("day of year {} does not match the date {} (day {})", doy,
                                    std::string_view(cached_date_, 10), cached_doy_));
    const char* prev_end = p;

    Record r;
    r.time = cached_days_ * kNsPerDay + (static_cast<TimeNs>(hh) * 3600 + mm * 60 + ss) * kNsPerSecond + frac;
    RecordLayout layout;
    int n = 0;
    for (; n < 4; ++n) {
      while (p < e && (is_blank(*p) || *p == '\0'))
        ++p;
      if (p == e) break;
      const char* vstart = p;
      const Number num = parse_number(p, e);
      if (num.end == nullptr || (num.end < e && !is_blank(*num.end) && *num.end != '\0' && *num.end != '|')) {
        const char* q = p;
        while (q < e && !is_blank(*q))
          ++q;
        return bad_record(lineno, col(vstart), element_name(n),
                          fmt::format("'{}' is not a number",
                                      std::string_view(vstart, static_cast<std::size_t>(q - vstart))));
      }
      if (!std::isfinite(num.value))
        return bad_record(lineno, col(vstart), element_name(n), "value out of range");
      p = num.end;
      r.gap[n] = classify_sentinel(num.value);
      r.value[n] = r.gap[n] == Gap::present ? num.value : kNaN;
      layout.width[n] = static_cast<std::uint8_t>(std::min<std::ptrdiff_t>(p - prev_end, 255));
      layout.decimals[n] = static_cast<std::uint8_t>(num.decimals);
      prev_end = p;
      if (p < e && *p == '|') break;
    }
    while (p < e && (is_blank(*p) || *p == '\0' || *p == '|'))
      ++p;
    if (p != e) return bad_record(lineno, col(p), "", "more than four values in a data record");
    if (n == 3 && element_count_ == 4 && header_.elements[3] == "NUL") {
      r.value[3] = kNaN;  // an omitted NUL column: nothing was ever there
      r.gap[3] = Gap::missing;
      ++n;
    } else if (n == 3 && element_count_ == 3) {
      r.value[3] = kNaN;
      r.gap[3] = Gap::not_recorded;
    } else if (n != 4) {
      return bad_record(lineno, col(p), element_name(n),
                        fmt::format("{} values in a data record, expected {}", n, element_count_));
    }
    if (have_last_ && r.time <= last_time_)
      return bad_record(lineno, col(tstart), "TIME",
                        r.time == last_time_ ? "time repeats the previous record's"
                                             : "time is before the previous record's");
    if (!have_last_) {
      layout.columns = static_cast<std::uint8_t>(element_count_);
      header_.layout = layout;
      const RecordLayout standard;
      standard_layout_ =
          element_count_ == 4 && layout.width == standard.width && layout.decimals == standard.decimals;
      if (sink_.on_header) sink_.on_header(header_);
    }
    have_last_ = true;
    last_time_ = r.time;
    push(r);
    return true;
  }

  std::string element_name(int i) const {
    if (i < 4 && !header_.columns[static_cast<std::size_t>(i)].empty())
      return header_.columns[static_cast<std::size_t>(i)];
    return fmt::format("value {}", i + 1);
  }

 public:
  // A line of exactly 70 characters, taken only when it is a conformant record (see feed_lines).
  bool fast_line(std::string_view line) {
    if (in_header_ || !standard_layout_ || !(sink_.summary ? record_fixed_summary(line) : record_fixed(line)))
      return false;
    ++lines_;
    return true;
  }

  // For files with a header and no records: tell the sink about the header at the end.
  void announce_header_if_needed() {
    if (!have_last_ && !in_header_ && !result_.error && sink_.on_header) sink_.on_header(header_);
  }

 private:
  const std::string& name_;
  const Sink& sink_;
  const ReadOptions& options_;
  ReadResult result_;
  Header header_;
  bool in_header_ = true;
  int element_count_ = 4;
  std::size_t lines_ = 0;
  Record* batch_;  // kBatch records, handed over when full (the lent Scratch's)
  std::size_t batched_ = 0;
  std::size_t records_ = 0;
  TimeNs first_time_ = 0;
  bool have_last_ = false;
  bool standard_layout_ = false;  // the first record was laid out as IAGA-2002 says: use record_fixed
  TimeNs last_time_ = 0;
  char cached_date_[10] = {};
  std::int64_t cached_days_ = 0;
  int cached_doy_ = 0;
  alignas(16) std::array<char, 32> day_template_{};  // make_day_template (zeros: matches no record)
};

}  // namespace

namespace {

// Feeds the complete lines of b[pos, total) to the parser; returns where the unfinished rest
// starts. Most IAGA-2002 lines are records of exactly 70 characters (71 with CR): the parser is
// offered that guess first, and takes it only when the whole record has the conformant layout
// (which also proves that no line end lies inside it); anything else is split by searching.
std::size_t feed_lines(Parser& parser, const char* b, std::size_t pos, std::size_t total, std::size_t& lineno,
                       bool& ok) {
  while (ok) {
    if (pos + 71 < total) {
      const char c70 = b[pos + 70];
      const std::size_t end = c70 == '\n' ? pos + 70 : (c70 == '\r' && b[pos + 71] == '\n') ? pos + 71 : 0;
      if (end != 0 && parser.fast_line(std::string_view(b + pos, 70))) {
        ++lineno;
        pos = end + 1;
        continue;
      }
    }
    const void* nl = std::memchr(b + pos, '\n', total - pos);
    if (!nl) break;
    const std::size_t end = static_cast<std::size_t>(static_cast<const char*>(nl) - b);
    ok = parser.line(std::string_view(b + pos, end - pos), ++lineno);
    pos = end + 1;
  }
  return pos;
}

}  // namespace

ReadResult parse_text(std::string_view text, const std::string& name, const Sink& sink,
                      const ReadOptions& options) {
  ScratchLease scratch;
  Parser parser(name, sink, options, (*scratch).batch);
  std::size_t lineno = 0;
  bool ok = true;
  const std::size_t pos = feed_lines(parser, text.data(), 0, text.size(), lineno, ok);
  const bool final_newline = !ok || pos >= text.size();
  if (ok && pos < text.size()) parser.line(text.substr(pos), ++lineno);
  parser.announce_header_if_needed();
  return parser.finish(final_newline);
}

TextHead parse_head(std::string_view text, const std::string& name, const Sink& sink,
                    const ReadOptions& options) {
  ScratchLease scratch;
  Parser parser(name, sink, options, (*scratch).batch);
  TextHead head;
  std::size_t pos = 0, lineno = 0;
  while (pos < text.size() && !parser.have_record()) {
    const void* nl = std::memchr(text.data() + pos, '\n', text.size() - pos);
    const std::size_t end =
        nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - text.data()) : text.size();
    if (!parser.line(text.substr(pos, end - pos), ++lineno) || !parser.clean()) return head;
    pos = end + 1;
  }
  if (!parser.have_record() || pos > text.size()) return head;  // no record, or the text ended with it
  parser.flush_records();
  head.clean = true;
  head.end = pos;
  head.first_time = parser.first_time();
  head.state = std::make_shared<const detail::HeadState>(parser.head_state());
  return head;
}

struct PartParser::Impl {
  Impl(const detail::HeadState& head, const Sink& sink)
      : parser(head, sink, strict, (*scratch).batch), lineno(head.lines) {}
  ScratchLease scratch;      // this thread's
  const ReadOptions strict;  // a line --skip-bad would pass over makes the part unclean
  Parser parser;
  std::size_t lineno;
  bool ok = true;
};

PartParser::PartParser(const TextHead& head, const Sink& sink) {
  if (head.clean && head.state) impl_ = std::make_unique<Impl>(*head.state, sink);
}

PartParser::~PartParser() = default;

void PartParser::feed(std::string_view lines) {
  if (!impl_ || !impl_->ok) return;
  Impl& m = *impl_;
  const std::size_t pos = feed_lines(m.parser, lines.data(), 0, lines.size(), m.lineno, m.ok);
  if (m.ok && pos < lines.size()) m.ok = m.parser.line(lines.substr(pos), ++m.lineno);
  m.ok = m.ok && m.parser.clean();
}

PartResult PartParser::finish() {
  PartResult out;
  if (!impl_ || !impl_->ok) return out;
  Parser& p = impl_->parser;
  p.flush_records();
  out.clean = true;
  out.records = p.records();
  out.first = p.first_time();
  out.last = out.records ? p.last_time() : 0;
  return out;
}

ReadResult read_stream(const std::string& path, const Sink& sink, const ReadOptions& options) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    ReadResult r;
    r.error = Error{path, 0, 0, "", std::strerror(errno)};
    return r;
  }
  ScratchLease scratch;
  Parser parser(path, sink, options, (*scratch).batch);
  // Reads of kChunk into the lent buffer; a line longer than that (no IAGA-2002 line is) gets a buffer
  // of its own, for this read only.
  constexpr std::size_t chunk = kChunk;
  std::size_t capacity = chunk + 4096;
  std::unique_ptr<char[]> own;
  char* buf = (*scratch).buf.get();
  std::size_t have = 0;  // bytes of an unfinished line carried over
  std::size_t lineno = 0;
  bool ok = true;
  bool final_newline = true;
  std::optional<Error> io_error;
  for (;;) {
    if (capacity - have < chunk) {  // a line longer than a chunk: room for it and a chunk more
      auto bigger = std::make_unique_for_overwrite<char[]>(have + chunk);
      std::memcpy(bigger.get(), buf, have);
      own = std::move(bigger);
      buf = own.get();
      capacity = have + chunk;
    }
    const ssize_t got = ::read(fd, buf + have, capacity - have);
    if (got < 0) {
      if (errno == EINTR) continue;
      io_error = Error{path, lineno, 0, "", std::string("read failed: ") + std::strerror(errno)};
      break;
    }
    const std::size_t total = have + static_cast<std::size_t>(got);
    if (got == 0) {
      if (total > 0) {
        final_newline = false;
        ok = parser.line(std::string_view(buf, total), ++lineno);
      }
      break;
    }
    const std::size_t pos = feed_lines(parser, buf, 0, total, lineno, ok);
    if (!ok) break;
    have = total - pos;
    std::memmove(buf, buf + pos, have);
  }
  ::close(fd);
  parser.announce_header_if_needed();
  ReadResult r = parser.finish(final_newline);
  if (io_error && !r.error) r.error = io_error;
  return r;
}

ReadResult read_file(const std::string& path, File& out, const ReadOptions& options) {
  out.path = path;
  out.records.clear();
  // Room for the records of the file (a conformant record line is 70 characters; size/40 leaves room for
  // shorter ones, and more only grow the vector), so that they are written once and not copied as it
  // grows: only the pages written are touched, and a year of day files was copied twice over before.
  if (struct stat st{}; ::stat(path.c_str(), &st) == 0 && st.st_size > 0)
    out.records.reserve(static_cast<std::size_t>(st.st_size) / 40 + 1);
  Sink sink;
  sink.on_header = [&out](const Header& h) { out.header = h; };
  sink.on_records = [&out](std::span<const Record> batch) {
    out.records.insert(out.records.end(), batch.begin(), batch.end());
  };
  ReadResult r = read_stream(path, sink, options);
  out.header.final_newline = r.final_newline;
  return r;
}

}  // namespace moura::iaga
