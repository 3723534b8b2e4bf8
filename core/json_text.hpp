// JSON text of a document whose strings may come from outside: file headers, servers, other DDS
// participants. nlohmann::json::dump throws on a string that is not UTF-8 (an IAGA-2002 header in
// Latin-1 aborted `moura iaga info`); here each invalid byte becomes U+FFFD and the document is still
// written, so a tool reports what it read instead of dying on a byte it only passes on.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace moura {

inline std::string json_text(const nlohmann::json& j, int indent = -1) {
  return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace moura
