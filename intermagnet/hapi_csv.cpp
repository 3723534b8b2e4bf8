#include "intermagnet/hapi_csv.hpp"

#include <charconv>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/number_text.hpp"

namespace moura::intermagnet {

std::optional<Error> parse_hapi_csv(std::string_view body, const std::string& name,
                                    std::vector<ReferenceMinute>& out) {
  std::size_t lineno = 0, pos = 0;
  TimeNs last = std::numeric_limits<TimeNs>::min();
  while (pos < body.size()) {
    std::size_t nl = body.find('\n', pos);
    if (nl == std::string_view::npos) nl = body.size();
    std::string_view line = body.substr(pos, nl - pos);
    pos = nl + 1;
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    std::vector<std::string_view> f;
    for (std::size_t b = 0;;) {
      const std::size_t comma = line.find(',', b);
      f.push_back(line.substr(b, comma == std::string_view::npos ? std::string_view::npos : comma - b));
      if (comma == std::string_view::npos) break;
      b = comma + 1;
    }
    if (f.size() != 4 && f.size() != 5)
      return Error{name, lineno, 1, "",
                   fmt::format("{} fields; HAPI Field_Vector rows are time,x,y,z[,f]", f.size())};
    const auto t = parse_iso8601(f[0]);
    if (!t) return Error{name, lineno, 1, "time", fmt::format("'{}' is not an ISO 8601 time", f[0])};
    if (*t <= last) return Error{name, lineno, 1, "time", "time does not increase"};
    last = *t;
    ReferenceMinute m{*t, NAN, NAN, NAN, NAN};
    double* dst[4] = {&m.x, &m.y, &m.z, &m.f};
    std::size_t col = f[0].size() + 2;
    for (std::size_t k = 1; k < f.size(); ++k) {
      std::string_view v = f[k];
      while (!v.empty() && v.front() == ' ')
        v.remove_prefix(1);
      while (!v.empty() && v.back() == ' ')
        v.remove_suffix(1);
      double x = 0;
      const auto res = from_chars_signed(v.data(), v.data() + v.size(), x);
      if (v.empty() || res.ec != std::errc() || res.ptr != v.data() + v.size() || !std::isfinite(x))
        return Error{name, lineno, col, fmt::format("field {}", k + 1),
                     fmt::format("'{}' is not a number", f[k])};
      if (x < 88888.0) *dst[k - 1] = x;  // 88888 and 99999 (with any decimals) are HAPI's fills here
      col += f[k].size() + 1;
    }
    out.push_back(m);
  }
  return std::nullopt;
}

}  // namespace moura::intermagnet
