#include "core/time.hpp"

#include <array>

namespace moura {

namespace chr = std::chrono;

std::optional<std::int64_t> days_from_civil(CivilDate date) {
  const chr::year_month_day ymd{chr::year{date.year}, chr::month{date.month}, chr::day{date.day}};
  if (!ymd.ok()) return std::nullopt;
  return chr::sys_days{ymd}.time_since_epoch().count();
}

CivilDate civil_from_days(std::int64_t days) {
  const chr::year_month_day ymd{chr::sys_days{chr::days{days}}};
  return {static_cast<int>(ymd.year()), static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day())};
}

unsigned day_of_year(CivilDate date) {
  const auto jan1 = days_from_civil({date.year, 1, 1});
  const auto d = days_from_civil(date);
  return static_cast<unsigned>(*d - *jan1 + 1);
}

namespace {

bool digits(std::string_view s, std::size_t pos, std::size_t n, int& out) {
  if (pos + n > s.size()) return false;
  int v = 0;
  for (std::size_t i = pos; i < pos + n; ++i) {
    const char c = s[i];
    if (c < '0' || c > '9') return false;
    v = v * 10 + (c - '0');
  }
  out = v;
  return true;
}

}  // namespace

std::optional<TimeNs> parse_iso8601(std::string_view s) {
  int y, mo, d, h, mi, se;
  if (!digits(s, 0, 4, y) || s.size() < 19 || s[4] != '-' || !digits(s, 5, 2, mo) || s[7] != '-' ||
      !digits(s, 8, 2, d) || (s[10] != 'T' && s[10] != ' ') || !digits(s, 11, 2, h) || s[13] != ':' ||
      !digits(s, 14, 2, mi) || s[16] != ':' || !digits(s, 17, 2, se))
    return std::nullopt;
  if (h > 24 || mi > 59 || se > 59 || (h == 24 && (mi != 0 || se != 0))) return std::nullopt;
  std::size_t pos = 19;
  TimeNs frac = 0;
  if (pos < s.size() && s[pos] == '.') {
    ++pos;
    int n = 0;
    while (pos < s.size() && s[pos] >= '0' && s[pos] <= '9') {
      if (n < 9) {
        frac = frac * 10 + (s[pos] - '0');
        ++n;
      }
      ++pos;
    }
    if (n == 0) return std::nullopt;
    for (; n < 9; ++n)
      frac *= 10;
  }
  if (pos < s.size() && s[pos] == 'Z') ++pos;
  if (pos != s.size()) return std::nullopt;
  const auto days = days_from_civil({y, static_cast<unsigned>(mo), static_cast<unsigned>(d)});
  if (!days || !representable_day(*days)) return std::nullopt;
  return *days * kNsPerDay + (static_cast<TimeNs>(h) * 3600 + mi * 60 + se) * kNsPerSecond + frac;
}

void append_iso8601(std::string& out, TimeNs t) {
  const std::int64_t days = floor_div(t, kNsPerDay);
  TimeNs rem = t - days * kNsPerDay;
  const CivilDate date = civil_from_days(days);
  const int secs = static_cast<int>(rem / kNsPerSecond);
  const TimeNs ns = rem % kNsPerSecond;
  std::array<char, 40> buf{};
  char* p = buf.data();
  auto put = [&p](int v, int width) {
    for (int i = width - 1; i >= 0; --i) {
      p[i] = static_cast<char>('0' + v % 10);
      v /= 10;
    }
    p += width;
  };
  if (date.year < 0 || date.year > 9999) {
    out += "invalid-time";
    return;
  }
  put(date.year, 4);
  *p++ = '-';
  put(static_cast<int>(date.month), 2);
  *p++ = '-';
  put(static_cast<int>(date.day), 2);
  *p++ = 'T';
  put(secs / 3600, 2);
  *p++ = ':';
  put(secs / 60 % 60, 2);
  *p++ = ':';
  put(secs % 60, 2);
  if (ns != 0) {
    *p++ = '.';
    if (ns % 1'000'000 == 0) {
      put(static_cast<int>(ns / 1'000'000), 3);
    } else if (ns % 1'000 == 0) {
      put(static_cast<int>(ns / 1'000), 6);
    } else {
      put(static_cast<int>(ns), 9);
    }
  }
  *p++ = 'Z';
  out.append(buf.data(), static_cast<std::size_t>(p - buf.data()));
}

std::string format_iso8601(TimeNs t) {
  std::string s;
  append_iso8601(s, t);
  return s;
}

}  // namespace moura
