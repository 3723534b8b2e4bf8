// Enum names through one table per enum: names[i] is the name of the enumerator whose value is i
// (the enums named this way count 0, 1, 2, ...). One lookup each way instead of a switch per enum.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

namespace moura {

// The name of e; `fallback` for a value outside the table.
template <class E, std::size_t N>
constexpr std::string_view enum_name(const std::array<std::string_view, N>& names, E e,
                                     std::string_view fallback = "?") {
  const auto i = static_cast<std::size_t>(e);
  return i < N ? names[i] : fallback;
}

// The enumerator named s (exactly), or nullopt.
template <class E, std::size_t N>
constexpr std::optional<E> enum_from_name(const std::array<std::string_view, N>& names, std::string_view s) {
  for (std::size_t i = 0; i < N; ++i)
    if (names[i] == s) return static_cast<E>(i);
  return std::nullopt;
}

}  // namespace moura
