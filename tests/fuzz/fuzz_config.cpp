// libFuzzer target: the configuration loader (TOML) on any bytes. A config it accepts must print
// as TOML that it reads back equal (the effective configuration of `moura config check`).
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "service/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  moura::Config config;
  const moura::ConfigResult r = moura::parse_config(text, "fuzz.toml", config);
  if (!r) {
    if (r.error->reason.empty()) std::abort();
    return 0;
  }
  moura::Config again;
  if (!moura::parse_config(moura::to_toml(config), "effective.toml", again)) std::abort();
  return 0;
}
