// libFuzzer target: the HAPI CSV reader (intermagnet/hapi_csv) on any bytes.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>
#include <vector>

#include "intermagnet/hapi_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<moura::intermagnet::ReferenceMinute> out;
  const auto error = moura::intermagnet::parse_hapi_csv(text, "fuzz.csv", out);
  if (error && (error->reason.empty() || error->line == 0)) std::abort();  // every refusal is located
  for (std::size_t i = 1; i < out.size(); ++i)
    if (out[i].time <= out[i - 1].time) std::abort();  // times strictly increase
  for (const auto& m : out)
    for (double v : {m.x, m.y, m.z, m.f})
      if (std::isinf(v) || v >= 88888.0) std::abort();  // fills are absent, never values
  return 0;
}
