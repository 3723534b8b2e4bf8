// The one error type at moura's edges: where (file, line, column, field) and why.
// Parsers and loaders return it as a value; `to_string()` gives `file:line:column: field: reason`.
#pragma once

#include <cstddef>
#include <string>
#include <utility>

namespace moura {

struct Error {
  std::string file;        // path, or "<stdin>", or empty when not from a file
  std::size_t line = 0;    // 1-based; 0 when not applicable
  std::size_t column = 0;  // 1-based; 0 when not applicable
  std::string field;       // the field, header or key concerned; may be empty
  std::string reason;

  std::string to_string() const {
    std::string s = file.empty() ? std::string("<input>") : file;
    if (line > 0) {
      s += ':' + std::to_string(line);
      if (column > 0) s += ':' + std::to_string(column);
    }
    s += ": ";
    if (!field.empty()) s += field + ": ";
    s += reason;
    return s;
  }
};

}  // namespace moura
