// One-minute X Y Z F as IAGA-2002 text (the fixed columns BGS writes), for the synthetic observatories
// that the tests and the benchmarks make. Header-only, without gtest.
#pragma once

#include <cmath>
#include <string>

#include <fmt/format.h>

#include "core/time.hpp"

namespace moura::test {

// The header of a synthetic SPT, one-minute XYZF; `source` says who made it.
inline std::string xyzf_minutes_header(const std::string& source) {
  std::string os;
  const auto line = [&](const std::string& label, const std::string& value) {
    os += fmt::format(" {:<22} {:<44}|\n", label, value);
  };
  line("Format", "IAGA-2002");
  line("Source of Data", source);
  line("Station Name", "San Pablo de los Montes");
  line("IAGA CODE", "SPT");
  line("Geodetic Latitude", "39.550");
  line("Geodetic Longitude", "355.650");
  line("Elevation", "922");
  line("Reported", "XYZF");
  line("Sensor Orientation", "XYZF");
  line("Digital Sampling", "1.0 seconds");
  line("Data Interval Type", "Filtered 1-minute (00:15-01:45)");
  line("Data Type", "variation");
  os += "DATE       TIME         DOY     SPTX      SPTY      SPTZ      SPTF   |\n";
  return os;
}

// One data record at minute `t`; F is |X Y Z|.
inline void append_xyzf_minute(std::string& os, TimeNs t, double x, double y, double z) {
  const double f = std::sqrt(x * x + y * y + z * z);
  const std::string iso = format_iso8601(t);  // YYYY-MM-DDTHH:MM:SSZ
  const CivilDate d = civil_from_days(floor_div(t, kNsPerDay));
  os += fmt::format("{} {}.000 {:03d}   {:10.2f}{:10.2f}{:10.2f}{:10.2f}\n", iso.substr(0, 10),
                    iso.substr(11, 8), day_of_year(d), x, y, z, f);
}

}  // namespace moura::test
