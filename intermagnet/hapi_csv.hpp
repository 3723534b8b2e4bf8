// HAPI CSV: the body of INTERMAGNET's HAPI data requests for Field_Vector, `time,x,y,z[,f]` a
// line (ISO 8601 times, nT), read into the minutes the reference client gives.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.hpp"
#include "core/time.hpp"

namespace moura::intermagnet {

// One minute of a reference observatory, from GIN (IAGA-2002) or HAPI (CSV).
struct ReferenceMinute {
  TimeNs time = 0;
  double x, y, z, f;  // nT, north east down; NaN where absent
};

// Parses a HAPI CSV body: `time,x,y,z[,f]` a line; fill values (99999, 88888) are absent.
std::optional<Error> parse_hapi_csv(std::string_view body, const std::string& name,
                                    std::vector<ReferenceMinute>& out);

}  // namespace moura::intermagnet
