// Any moura topic's sample as JSON (for `moura monitor --json` and the tests): the IDL's field
// names, NaN as null, times both as nanoseconds and as ISO 8601.
#pragma once

#include <nlohmann/json.hpp>

#include "service/dds/dds.hpp"

namespace moura::dds {

nlohmann::json to_json(const TopicSpec& spec, const void* sample);

}  // namespace moura::dds
