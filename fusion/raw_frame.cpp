#include "fusion/raw_frame.hpp"

#include <isa-l/crc.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/number_text.hpp"

namespace moura {

namespace {

constexpr std::array<std::string_view, kRawFrameColumns> kColumnNames{
    "time_utc", "seq",    "x1_set",   "x1_reset", "y1_set",   "y1_reset", "z1_set",  "z1_reset", "x2_set",
    "x2_reset", "y2_set", "y2_reset", "z2_set",   "z2_reset", "vreg",     "tmp1",    "tmp2",     "acc_x",
    "acc_y",    "acc_z",  "coil_x1",  "coil_y1",  "coil_z1",  "coil_x2",  "coil_y2", "coil_z2",  "crc"};

std::string_view strip_cr(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  return line;
}

FrameError at(std::size_t column, int field, std::string reason) {
  return {column, std::string(kColumnNames[static_cast<std::size_t>(field)]), std::move(reason), false};
}

bool parse_finite(std::string_view text, double& out) {
  if (text.empty()) return false;
  const char* last = text.data() + text.size();
  const auto r = from_chars_signed(text.data(), last, out);
  return r.ec == std::errc() && r.ptr == last && std::isfinite(out);
}

// The value of each hexadecimal digit, 16 for any other byte.
constexpr std::array<std::uint8_t, 256> kHexValue = [] {
  std::array<std::uint8_t, 256> t{};
  for (auto& v : t)
    v = 16;
  for (int c = 0; c < 10; ++c)
    t[static_cast<std::size_t>('0' + c)] = static_cast<std::uint8_t>(c);
  for (int c = 0; c < 6; ++c) {
    t[static_cast<std::size_t>('a' + c)] = static_cast<std::uint8_t>(10 + c);
    t[static_cast<std::size_t>('A' + c)] = static_cast<std::uint8_t>(10 + c);
  }
  return t;
}();

bool parse_hex32(std::string_view text, std::uint32_t& out) {
  if (text.size() != 8) return false;
  std::uint32_t v = 0, bad = 0;
  for (char c : text) {
    const std::uint32_t d = kHexValue[static_cast<unsigned char>(c)];
    bad |= d & 16;
    v = v << 4 | (d & 15);
  }
  if (bad) return false;
  out = v;
  return true;
}

}  // namespace

std::uint32_t crc32_of(std::string_view bytes) {
  // ISA-L's reflected CRC-32 IEEE with an initial 0 is zlib's crc32(0, …), folded with carry-less
  // multiplications where the processor has them (tests/fusion/raw_frame_test.cpp checks the two agree).
  return ::crc32_gzip_refl(0, reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
}

std::optional<FrameError> check_raw_frame_header(std::string_view line) {
  line = strip_cr(line);
  if (line == kRawFrameHeader) return std::nullopt;
  // Name the first column that differs, so that a reordered or misspelt header is easy to mend.
  std::size_t pos = 0;
  for (int k = 0; k < kRawFrameColumns; ++k) {
    const std::size_t comma = line.find(',', pos);
    const std::string_view name = line.substr(pos, comma == std::string_view::npos ? comma : comma - pos);
    if (name != kColumnNames[static_cast<std::size_t>(k)])
      return FrameError{pos + 1, std::string(name),
                        "expected column '" + std::string(kColumnNames[static_cast<std::size_t>(k)]) +
                            "' (raw frame CSV v1)",
                        false};
    if (comma == std::string_view::npos) {
      if (k + 1 < kRawFrameColumns)
        return FrameError{line.size() + 1, "", "header ends after " + std::to_string(k + 1) + " columns",
                          false};
      break;
    }
    pos = comma + 1;
  }
  return FrameError{pos + 1, "", "extra columns after 'crc'", false};
}

namespace {

// The common case in one pass: a line that is well formed in the plain form that the writers emit
// (parse_plain_decimal's numbers, 8 hex digits or nothing for the CRC). True when `out` holds the
// frame that the full parser would give; false when the line is anything else, good or bad: the
// full parser then decides, and names the field and the reason. `out` may be partly written.
bool two_digits(const char* p, int& v) {
  const auto a = static_cast<unsigned>(p[0] - '0'), b = static_cast<unsigned>(p[1] - '0');
  v = static_cast<int>(10 * a + b);
  return a < 10 && b < 10;
}

// "YYYY-MM-DDTHH:MM:SS[.f…]Z" of a day already seen: the time of day read here, the date's start taken
// from `day` (which only parse_iso8601 fills). Anything else (another day, a leap second, 24:00:00, a
// space for the T) goes through parse_iso8601.
bool parse_time(std::string_view s, TimeNs& out, RawFrameDay& day) {
  int h = 0, mi = 0, se = 0;
  if (day.valid && s.size() >= 20 && std::memcmp(s.data(), day.date.data(), day.date.size()) == 0 &&
      s[10] == 'T' && s[13] == ':' && s[16] == ':' && two_digits(s.data() + 11, h) &&
      two_digits(s.data() + 14, mi) && two_digits(s.data() + 17, se) && h < 24 && mi < 60 && se < 60) {
    TimeNs frac = 0;
    std::size_t pos = 19;
    if (s[pos] == '.') {
      int n = 0;
      for (++pos; pos < s.size() && static_cast<unsigned>(s[pos] - '0') < 10; ++pos)
        if (n < 9) {
          frac = frac * 10 + (s[pos] - '0');
          ++n;
        }
      if (n == 0) return false;
      for (; n < 9; ++n)
        frac *= 10;
    }
    if (pos + 1 != s.size() || s[pos] != 'Z') return false;
    out = day.start + (static_cast<TimeNs>(h) * 3600 + mi * 60 + se) * kNsPerSecond + frac;
    return true;
  }
  const auto t = parse_iso8601(s);
  if (!t) return false;
  out = *t;
  if (s.size() >= 10) {  // remember the day: its start is the time less the time of day
    const auto midnight = parse_iso8601(std::string(s.substr(0, 10)) + "T00:00:00Z");
    day.valid = midnight.has_value();
    if (midnight) {
      std::memcpy(day.date.data(), s.data(), day.date.size());
      day.start = *midnight;
    }
  }
  return true;
}

bool parse_plain_frame(std::string_view line, RawFrame& out, RawFrameDay& day) {
  const char* p = line.data();
  const char* const end = p + line.size();
  const auto* comma = static_cast<const char*>(std::memchr(p, ',', line.size()));
  if (!comma || comma == p || comma[-1] != 'Z') return false;
  if (!parse_time(std::string_view(p, static_cast<std::size_t>(comma - p)), out.time, day)) return false;
  p = comma + 1;
  std::uint64_t seq = 0;
  const char* const s0 = p;
  while (p < end && static_cast<unsigned>(*p - '0') < 10 && p - s0 < 19) {
    seq = seq * 10 + static_cast<unsigned>(*p - '0');
    ++p;
  }
  if (p == s0 || p == end || *p != ',' || seq > std::numeric_limits<std::uint32_t>::max()) return false;
  out.seq = static_cast<std::uint32_t>(seq);
  ++p;
  double* const targets[24] = {&out.set[0],   &out.reset[0], &out.set[1],   &out.reset[1], &out.set[2],
                               &out.reset[2], &out.set[3],   &out.reset[3], &out.set[4],   &out.reset[4],
                               &out.set[5],   &out.reset[5], &out.vreg,     &out.tmp1,     &out.tmp2,
                               &out.acc[0],   &out.acc[1],   &out.acc[2],   &out.coil[0],  &out.coil[1],
                               &out.coil[2],  &out.coil[3],  &out.coil[4],  &out.coil[5]};
  for (double* target : targets) {
    if (p < end && *p == '+' && p + 1 < end && p[1] != '-')
      ++p;  // as parse_finite ("+-5" to the full parser)
    const char* const q = parse_plain_decimal(p, end, *target);
    if (!q || q == end || *q != ',') return false;
    p = q + 1;
  }
  if (!(out.vreg > 0)) return false;
  out.has_crc = p != end;
  if (out.has_crc) {
    std::uint32_t crc = 0;
    if (!parse_hex32(std::string_view(p, static_cast<std::size_t>(end - p)), crc)) return false;
    if (crc != crc32_of(std::string_view(line.data(), static_cast<std::size_t>(p - 1 - line.data()))))
      return false;
  }
  return true;
}

// The full parser: every field split first, then each judged in turn; the first wrong one is named.
std::optional<FrameError> parse_raw_frame_fields(std::string_view line, RawFrame& out) {
  std::array<std::string_view, kRawFrameColumns> field;
  std::array<std::size_t, kRawFrameColumns> start{};
  std::size_t pos = 0;
  for (int k = 0; k < kRawFrameColumns; ++k) {
    const auto i = static_cast<std::size_t>(k);
    start[i] = pos;
    const std::size_t comma = line.find(',', pos);
    if (k + 1 < kRawFrameColumns) {
      if (comma == std::string_view::npos)
        return at(line.size() + 1, k + 1 < kRawFrameColumns ? k + 1 : k,
                  "missing: the line has " + std::to_string(k + 1) + " of " +
                      std::to_string(kRawFrameColumns) + " fields");
      field[i] = line.substr(pos, comma - pos);
      pos = comma + 1;
    } else {
      if (comma != std::string_view::npos) return at(comma + 1, k, "extra fields after the crc");
      field[i] = line.substr(pos);
    }
  }

  const auto t = parse_iso8601(field[0]);
  if (!t || field[0].empty() || field[0].back() != 'Z')
    return at(1, 0, "not an ISO 8601 UTC time (YYYY-MM-DDTHH:MM:SS[.f]Z)");
  out.time = *t;

  {
    std::uint64_t seq = 0;
    const std::string_view s = field[1];
    const auto r = std::from_chars(s.data(), s.data() + s.size(), seq);
    if (s.empty() || r.ec != std::errc() || r.ptr != s.data() + s.size() ||
        seq > std::numeric_limits<std::uint32_t>::max())
      return at(start[1] + 1, 1, "not an unsigned 32-bit frame counter");
    out.seq = static_cast<std::uint32_t>(seq);
  }

  for (int a = 0; a < kAxisCount; ++a) {
    const auto ai = static_cast<std::size_t>(a);
    const int fs = 2 + 2 * a, fr = 3 + 2 * a;
    if (!parse_finite(field[static_cast<std::size_t>(fs)], out.set[ai]))
      return at(start[static_cast<std::size_t>(fs)] + 1, fs, "not a number of ADC counts");
    if (!parse_finite(field[static_cast<std::size_t>(fr)], out.reset[ai]))
      return at(start[static_cast<std::size_t>(fr)] + 1, fr, "not a number of ADC counts");
  }
  double* const scalars[] = {&out.vreg,    &out.tmp1,    &out.tmp2,    &out.acc[0],
                             &out.acc[1],  &out.acc[2],  &out.coil[0], &out.coil[1],
                             &out.coil[2], &out.coil[3], &out.coil[4], &out.coil[5]};
  for (int k = 14; k <= 25; ++k) {
    const auto i = static_cast<std::size_t>(k);
    if (!parse_finite(field[i], *scalars[k - 14])) return at(start[i] + 1, k, "not a finite number");
  }
  if (!(out.vreg > 0)) return at(start[14] + 1, 14, "the bridge supply must be positive");

  out.has_crc = !field[26].empty();
  if (out.has_crc) {
    std::uint32_t crc = 0;
    if (!parse_hex32(field[26], crc)) return at(start[26] + 1, 26, "not 8 hexadecimal digits");
    const std::uint32_t actual = crc32_of(line.substr(0, start[26] - 1));
    if (crc != actual) {
      FrameError e = at(start[26] + 1, 26, "CRC-32 mismatch: the line's bytes give " + hex8(actual));
      e.crc = true;
      return e;
    }
  }
  return std::nullopt;
}

}  // namespace

std::optional<FrameError> parse_raw_frame(std::string_view line, RawFrame& out, RawFrameDay& day) {
  line = strip_cr(line);
  if (parse_plain_frame(line, out, day)) return std::nullopt;
  return parse_raw_frame_fields(line, out);
}

std::optional<FrameError> parse_raw_frame(std::string_view line, RawFrame& out) {
  RawFrameDay day;
  return parse_raw_frame(line, out, day);
}

std::optional<FrameError> parse_raw_frame_reference(std::string_view line, RawFrame& out) {
  return parse_raw_frame_fields(strip_cr(line), out);
}

void append_raw_frame(std::string& out, const RawFrame& f, bool with_crc) {
  const std::size_t line_start = out.size();
  append_iso8601(out, f.time);
  out += ',';
  append_integer(out, f.seq);
  for (int a = 0; a < kAxisCount; ++a) {
    out += ',';
    append_number(out, f.set[static_cast<std::size_t>(a)], 3);
    out += ',';
    append_number(out, f.reset[static_cast<std::size_t>(a)], 3);
  }
  out += ',';
  append_number(out, f.vreg, 6);
  out += ',';
  append_number(out, f.tmp1, 3);
  out += ',';
  append_number(out, f.tmp2, 3);
  for (double a : f.acc) {
    out += ',';
    append_number(out, a, 6);
  }
  for (double c : f.coil) {
    out += ',';
    append_number(out, c, 3);
  }
  const std::uint32_t crc = crc32_of(std::string_view(out).substr(line_start));
  out += ',';
  if (with_crc) out += hex8(crc);
  out += '\n';
}

}  // namespace moura
