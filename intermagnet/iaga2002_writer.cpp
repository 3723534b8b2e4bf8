// IAGA-2002 writer: header lines at their fixed widths, the column line and the data records.
#include <cmath>
#include <iterator>
#include <limits>

#include <fmt/format.h>

#include "intermagnet/iaga2002.hpp"

namespace moura::iaga {

namespace {

std::string pad(std::string_view s, std::size_t width) {
  std::string out(s);
  if (out.size() < width) out.append(width - out.size(), ' ');
  return out;
}

}  // namespace

std::string standard_column_line(std::string_view iaga_code, const std::array<std::string, 4>& elements,
                                 int element_count) {
  std::string s = "DATE       TIME         DOY     ";
  for (int i = 0; i < element_count; ++i) {
    const std::string name = std::string(iaga_code) + elements[static_cast<std::size_t>(i)];
    s += i + 1 < element_count ? pad(name, 10) : pad(name, 7);
  }
  s += '|';
  return s;
}

void append_records(std::string& out, const Header& header, std::span<const Record> records,
                    std::string_view line_end) {
  std::int64_t cached_day = std::numeric_limits<std::int64_t>::min();
  char date[16] = {};
  int doy = 0;
  const int n = header.layout.columns;
  for (const Record& r : records) {
    std::int64_t day = floor_div(r.time, kNsPerDay);
    TimeNs in_day = r.time - day * kNsPerDay;
    // 24:00:00.000 is written as the next day's 00:00:00.000: both name the same instant.
    if (day != cached_day) {
      const CivilDate c = civil_from_days(day);
      fmt::format_to_n(date, sizeof date, "{:04d}-{:02d}-{:02d}", c.year, c.month, c.day);
      doy = static_cast<int>(day_of_year(c));
      cached_day = day;
    }
    const TimeNs secs = in_day / kNsPerSecond;
    const int ms = static_cast<int>((in_day % kNsPerSecond) / 1'000'000);
    fmt::format_to(std::back_inserter(out), "{} {:02d}:{:02d}:{:02d}.{:03d} {:03d}",
                   std::string_view(date, 10), secs / 3600, secs / 60 % 60, secs % 60, ms, doy);
    for (int i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      double v = r.value[k];
      if (r.gap[k] != Gap::present)
        v = sentinel_value(r.gap[k]);
      else if (!std::isfinite(v))
        v = 99999.0;
      fmt::format_to(std::back_inserter(out), "{:>{}.{}f}", v, header.layout.width[k],
                     header.layout.decimals[k]);
    }
    out += line_end;
  }
}

std::string write_text(const Header& header, std::span<const Record> records, const WriteOptions& options) {
  const LineEnding le = options.line_ending.value_or(header.line_ending);
  const std::string_view eol = le == LineEnding::crlf ? "\r\n" : "\n";
  std::string out;
  out.reserve(2048 + records.size() * 72);
  for (const HeaderLine& h : header.lines) {
    if (h.kind == HeaderLine::Kind::comment) {
      out += " #";
      out += pad(h.text, 67);
    } else {
      out += ' ';
      out += pad(h.label, 23);
      out += pad(h.text, 45);
    }
    out += '|';
    out += eol;
  }
  out += header.column_line.empty()
             ? standard_column_line(header.iaga_code(), header.elements, header.layout.columns)
             : header.column_line;
  out += eol;
  append_records(out, header, records, eol);
  if (!options.final_newline.value_or(header.final_newline) && out.size() >= eol.size())
    out.resize(out.size() - eol.size());
  return out;
}

}  // namespace moura::iaga
