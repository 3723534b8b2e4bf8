// JSON text of a document whose strings may come from outside: file headers, servers, other DDS
// participants. nlohmann::json::dump throws on a string that is not UTF-8 (an IAGA-2002 header in
// Latin-1 aborted `moura iaga info`); here each invalid byte becomes U+FFFD and the document is still
// written, so a tool reports what it read instead of dying on a byte it only passes on.
#pragma once

#include <cmath>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

namespace moura {

inline std::string json_text(const nlohmann::json& j, int indent = -1) {
  return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

// v rounded to `decimals` places as the reports print it: NaN when not finite, never "-0".
inline double round_to(double v, int decimals) {
  if (!std::isfinite(v)) return std::numeric_limits<double>::quiet_NaN();
  const double scale = std::pow(10.0, decimals);
  const double r = std::round(v * scale) / scale;
  return r == 0 ? 0.0 : r;
}

// The same rounded number in JSON, null when absent (nlohmann::json or ordered_json).
template <class Json>
Json json_rounded(double v, int decimals) {
  const double r = round_to(v, decimals);
  return std::isfinite(r) ? Json(r) : Json(nullptr);
}

}  // namespace moura
