// The one configuration loader of moura: TOML (toml++) into the plain value types of
// fusion/instrument_config.hpp, validated here and nowhere else. Every error names the file, line,
// column and dotted key, and the reason; a key the schema does not know is an error (a typo never
// falls back to a default). The schema is docs/config.md; later issues add their sections here.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "core/error.hpp"
#include "fusion/instrument_config.hpp"

namespace moura {

struct ConfigResult {
  std::optional<Error> error;
  explicit operator bool() const { return !error.has_value(); }
};

// Parses TOML text (`name` is used in messages).
ConfigResult parse_config(std::string_view text, const std::string& name, Config& out);
// Reads and parses a file.
ConfigResult load_config(const std::string& path, Config& out);

// The effective configuration, every value spelt out, as TOML that parse_config reads back equal.
std::string to_toml(const Config& config);

}  // namespace moura
