// The names of the reference client's enumerations (intermagnet/reference_client.hpp), apart from the
// client: the configuration loader needs them, and it is linked into the `moura` front end, which has no
// libcurl (moura_iaga2002, intermagnet/CMakeLists.txt).
#include <array>

#include "core/enum_names.hpp"
#include "intermagnet/reference_client.hpp"

namespace moura::intermagnet {

namespace {

// Names by enumerator value (core/enum_names.hpp).
constexpr std::array<std::string_view, 2> kApiNames{"gin", "hapi"};
constexpr std::array<std::string_view, 6> kPublicationStateNames{"best-avail", "definitive", "quasi-def",
                                                                 "adjusted",   "reported",   "adj-or-rep"};

}  // namespace

std::string_view to_string(Api api) {
  return enum_name(kApiNames, api, "hapi");
}

std::optional<Api> api_from_string(std::string_view s) {
  return enum_from_name<Api>(kApiNames, s);
}

std::string_view to_string(PublicationState s) {
  return enum_name(kPublicationStateNames, s, "adj-or-rep");
}

std::optional<PublicationState> publication_state_from_string(std::string_view s) {
  return enum_from_name<PublicationState>(kPublicationStateNames, s);
}

}  // namespace moura::intermagnet
