// IAGA-2002 header and file accessors: the standard fields, the comments moura reads (DECBAS,
// start time, duration), data type and interval; and the data type's name.
#include <charconv>
#include <cmath>
#include <string>

#include "core/enum_names.hpp"
#include "core/number_text.hpp"
#include "intermagnet/iaga2002.hpp"
#include "intermagnet/iaga2002_text.hpp"

namespace moura::iaga {

using namespace detail;

std::string_view to_string(DataType type) {
  static constexpr std::array<std::string_view, 5> kNames{"unknown", "variation", "provisional",
                                                          "quasi-definitive", "definitive"};
  return enum_name(kNames, type, "unknown");
}

std::string Header::field(std::string_view label) const {
  const std::string want = normalise_label(label);
  for (const HeaderLine& h : lines)
    if (h.kind == HeaderLine::Kind::field && normalise_label(h.label) == want) return h.text;
  return {};
}

std::optional<double> Header::number_field(std::string_view label) const {
  const std::string v = field(label);
  const std::string_view t = trim(v);
  if (t.empty()) return std::nullopt;
  double out = 0;
  auto r = from_chars_signed(t.data(), t.data() + t.size(), out);
  if (r.ec != std::errc() || !std::isfinite(out)) return std::nullopt;
  return out;
}

namespace {

// A comment `# Key   value ...` whose key matches (any case, '-' or blank alike, optional ':').
std::optional<std::string_view> comment_value(const Header& h, std::string_view key) {
  for (const HeaderLine& l : h.lines) {
    if (l.kind != HeaderLine::Kind::comment) continue;
    const std::string_view t = trim(l.text);
    std::size_t i = 0, j = 0;
    while (i < t.size() && j < key.size()) {
      const char a = ascii_upper(t[i]), b = ascii_upper(key[j]);
      if (a == b || ((a == '-' || a == ' ') && (b == '-' || b == ' '))) {
        ++i;
        ++j;
      } else {
        break;
      }
    }
    if (j != key.size()) continue;
    if (i < t.size() && t[i] == ':') ++i;
    if (i < t.size() && !is_blank(t[i])) continue;
    return trim(t.substr(i));
  }
  return std::nullopt;
}

std::optional<double> leading_number(std::string_view s) {
  s = trim(s);
  double v = 0;
  auto r = from_chars_signed(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || !std::isfinite(v)) return std::nullopt;
  return v;
}

}  // namespace

std::optional<double> Header::decbas_tenth_arcmin() const {
  const auto v = comment_value(*this, "DECBAS");
  if (!v) return std::nullopt;
  return leading_number(*v);
}

std::optional<double> Header::k9_limit_nt() const {
  const auto v = comment_value(*this, "K9-limit");
  if (!v) return std::nullopt;
  const auto k9 = leading_number(*v);
  if (!k9 || !(*k9 > 0)) return std::nullopt;
  return k9;
}

std::optional<TimeNs> Header::start_time() const {
  const auto v = comment_value(*this, "Start Time");
  if (!v) return std::nullopt;
  // "2020-01-06T00:00:00Z", or date and time as two words: "2020-01-06 00:00:00.000".
  const std::string_view s = *v;
  const std::size_t sp = s.find_first_of(" \t");
  if (auto t = parse_iso8601(s.substr(0, sp))) return t;
  if (sp == 10) {
    const std::string_view rest = trim(s.substr(sp));
    const std::string joined =
        std::string(s.substr(0, 10)) + "T" + std::string(rest.substr(0, rest.find_first_of(" \t")));
    return parse_iso8601(joined);
  }
  return std::nullopt;
}

std::optional<double> Header::duration_s() const {
  const auto v = comment_value(*this, "Duration-in-seconds");
  if (!v) return std::nullopt;
  return leading_number(*v);
}

DataType Header::data_type() const {
  const std::string t = to_upper(trim(field("Data Type")));
  if (t.empty()) return DataType::unknown;
  if (istarts_with(t, "QUASI") || t == "Q") return DataType::quasi_definitive;
  if (istarts_with(t, "DEF") || t == "D") return DataType::definitive;
  if (istarts_with(t, "PROV") || istarts_with(t, "ADJ") || t == "P" || t == "A") return DataType::provisional;
  if (istarts_with(t, "VAR") || istarts_with(t, "REP") || t == "V" || t == "R") return DataType::variation;
  return DataType::unknown;
}

std::optional<double> Header::interval_s() const {
  const std::string t = to_upper(field("Data Interval Type"));
  if (!t.empty()) {
    struct Unit {
      const char* word;
      double seconds;
    };
    static constexpr Unit units[] = {{"SEC", 1}, {"MIN", 60}, {"HOUR", 3600}, {"HOR", 3600}, {"DAY", 86400}};
    for (const Unit& u : units) {
      const std::size_t at = t.find(u.word);
      if (at == std::string::npos) continue;
      // "1-minute", "10-second"; a bare unit word means one.
      std::size_t b = at;
      if (b > 0 && (t[b - 1] == '-' || t[b - 1] == ' ')) --b;
      std::size_t d = b;
      while (d > 0 && is_digit(t[d - 1]))
        --d;
      double count = 1;
      if (d < b) count = std::stod(t.substr(d, b - d));
      return count * u.seconds;
    }
    if (t.find("DAILY") != std::string::npos) return 86400.0;
  }
  if (auto d = duration_s()) return d;
  return std::nullopt;
}

std::string Header::reported() const {
  std::string s;
  for (int i = 0; i < layout.columns && i < 4; ++i)
    s += elements[static_cast<std::size_t>(i)];
  if (s.empty()) s = to_upper(trim(field("Reported")));
  return s;
}

double File::interval_s() const {
  TimeNs best = 0;
  for (std::size_t i = 1; i < records.size(); ++i) {
    const TimeNs d = records[i].time - records[i - 1].time;
    if (d > 0 && (best == 0 || d < best)) best = d;
  }
  if (best > 0) return seconds_from_ns(best);
  return header.interval_s().value_or(0.0);
}

DataType File::data_type() const {
  const DataType t = header.data_type();
  if (t != DataType::unknown) return t;
  // The file name's letter: esk20031029dmin.min -> d(efinitive).
  std::string base =
      path.substr(path.find_last_of('/') == std::string::npos ? 0 : path.find_last_of('/') + 1);
  base = to_upper(base.substr(0, base.find('.')));
  for (std::string_view suffix : {"MIN", "SEC", "HOR", "DAY"}) {
    if (base.size() > suffix.size() + 1 &&
        base.compare(base.size() - suffix.size(), suffix.size(), suffix) == 0) {
      switch (base[base.size() - suffix.size() - 1]) {
        case 'V':
          return DataType::variation;
        case 'P':
          return DataType::provisional;
        case 'Q':
          return DataType::quasi_definitive;
        case 'D':
          return DataType::definitive;
        default:
          return DataType::unknown;
      }
    }
  }
  return DataType::unknown;
}

}  // namespace moura::iaga
