#include "service/synthetic_reference.hpp"

#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "fusion/reference_field.hpp"
#include "intermagnet/iaga2002.hpp"

namespace moura {

namespace {

std::string header_line(const std::string& label, const std::string& value) {
  return fmt::format(" {:<23}{:<45}|\n", label, value);
}

std::string query_value(std::string_view target, std::string_view key) {
  const std::string k = std::string(key) + "=";
  std::size_t p = 0;
  while ((p = target.find(k, p)) != std::string_view::npos) {
    if (p == 0 || target[p - 1] == '?' || target[p - 1] == '&') {
      const std::size_t start = p + k.size();
      const std::size_t end = target.find('&', start);
      return std::string(
          target.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
    }
    p += k.size();
  }
  return {};
}

}  // namespace

std::string synthetic_iaga(const SyntheticFieldConfig& field, const std::string& code, std::int64_t first_day,
                           int days, TimeNs published) {
  const std::string head =
      header_line("Format", "IAGA-2002") + header_line("Source of Data", "moura (synthetic field)") +
      header_line("Station Name", "Synthetic " + code) + header_line("IAGA Code", code) +
      header_line("Geodetic Latitude", "39.550") + header_line("Geodetic Longitude", "355.650") +
      header_line("Elevation", "922") + header_line("Reported", "XYZF") +
      header_line("Sensor Orientation", "XYZF") + header_line("Digital Sampling", "1 second") +
      header_line("Data Interval Type", "1-minute") + header_line("Data Type", "variation") +
      iaga::standard_column_line(code, {"X", "Y", "Z", "F"}, 4) + "\n";
  iaga::Header header;
  iaga::Sink sink;
  sink.on_header = [&](const iaga::Header& h) { header = h; };
  iaga::parse_text(head, "synthetic", sink);
  std::vector<iaga::Record> records;
  const TimeNs from = first_day * kNsPerDay, to = (first_day + days) * kNsPerDay;
  for (TimeNs t = from; t < to && t <= published; t += 60 * kNsPerSecond) {
    const Vector3 b = synthetic_field(field, t);
    iaga::Record r;
    r.time = t;
    // Rounded to the format's 0.01 nT first, so that F agrees with the X Y Z written.
    const auto round2 = [](double v) { return std::round(v * 100) / 100; };
    r.value = {round2(b[0]), round2(b[1]), round2(b[2]), 0};
    r.value[3] =
        round2(std::sqrt(r.value[0] * r.value[0] + r.value[1] * r.value[1] + r.value[2] * r.value[2]));
    records.push_back(r);
  }
  return iaga::write_text(header, records);
}

std::optional<GinRequest> parse_gin_request(std::string_view target) {
  if (target.find("Request=GetData") == std::string_view::npos) return std::nullopt;
  const std::string date = query_value(target, "dataStartDate");
  const auto t = parse_iso8601(date + "T00:00:00Z");
  if (!t) return std::nullopt;
  GinRequest r;
  r.first_day = floor_div(*t, kNsPerDay);
  const std::string n = query_value(target, "dataDuration");
  r.days = n.empty() ? 1 : std::max(1, std::atoi(n.c_str()));
  r.observatory = query_value(target, "observatoryIagaCode");
  return r;
}

}  // namespace moura
