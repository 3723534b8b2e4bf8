// The one time type of moura (docs/architecture.md §8): UTC, int64 nanoseconds since the Unix epoch inside,
// ISO 8601 with `Z` at the edges. Leap seconds are not represented (neither IAGA-2002 nor the
// instrument stamps them).
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace moura {

using TimeNs = std::int64_t;

inline constexpr TimeNs kNsPerSecond = 1'000'000'000;
inline constexpr TimeNs kNsPerMinute = 60 * kNsPerSecond;
inline constexpr TimeNs kNsPerDay = 86'400 * kNsPerSecond;

// Seconds (a double: configurations, durations) to TimeNs, rounded to the nearest nanosecond, and back:
// the one rule for such conversions.
inline TimeNs ns_from_seconds(double s) {
  return static_cast<TimeNs>(std::llround(s * 1e9));
}
constexpr double seconds_from_ns(TimeNs t) {
  return static_cast<double>(t) / 1e9;
}

// Days that TimeNs can hold whole (1677-09-22 .. 2262-04-10): dates outside are rejected at the edges.
inline constexpr std::int64_t kFirstDay = -106'751;
inline constexpr std::int64_t kLastDay = 106'749;
constexpr bool representable_day(std::int64_t days) {
  return days >= kFirstDay && days <= kLastDay;
}

struct CivilDate {
  int year;
  unsigned month;  // 1..12
  unsigned day;    // 1..31
};

// Days since 1970-01-01 of a proleptic Gregorian date; nullopt when the date does not exist.
std::optional<std::int64_t> days_from_civil(CivilDate date);
CivilDate civil_from_days(std::int64_t days);
// 1-based day of the year.
unsigned day_of_year(CivilDate date);

// Parses ISO 8601 UTC: `YYYY-MM-DDTHH:MM:SS[.fffffffff]Z` (also a space for `T`, and no `Z`).
// nullopt when the text is not such a time.
std::optional<TimeNs> parse_iso8601(std::string_view text);

// Formats `YYYY-MM-DDTHH:MM:SSZ`, with as many fractional digits as needed (0, 3, 6 or 9).
std::string format_iso8601(TimeNs t);
// Appends the same to `out` (no allocation beyond the string's growth).
void append_iso8601(std::string& out, TimeNs t);

// Floor division helpers for negative times.
constexpr std::int64_t floor_div(std::int64_t a, std::int64_t b) {
  std::int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

}  // namespace moura
