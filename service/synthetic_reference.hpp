// A reference observatory made from the simulator's synthetic field ([simulator] field, with its
// storm): one-minute X Y Z F as IAGA-2002, the way a GIN answers GetData, published up to a given
// time. `moura demo` serves it over HTTP on 127.0.0.1, and the service's tests do too.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/time.hpp"
#include "fusion/instrument_config.hpp"

namespace moura {

// IAGA-2002 of `days` days from `first_day` (days since the epoch), minutes up to `published`
// (inclusive); a day not yet begun has the header only.
std::string synthetic_iaga(const SyntheticFieldConfig& field, const std::string& iaga_code,
                           std::int64_t first_day, int days, TimeNs published);

// The first day and day count of a GIN GetData request target (dataStartDate, dataDuration).
struct GinRequest {
  std::int64_t first_day = 0;
  int days = 1;
  std::string observatory;
};
std::optional<GinRequest> parse_gin_request(std::string_view target);

}  // namespace moura
