#pragma once
// Names of enum values for options and files, from one table per enum, so parsing,
// printing and the "valid: ..." list of an error message cannot drift apart.
#include <fmt/format.h>

#include <array>
#include <string>
#include <string_view>

#include "vitrine/core/error.h"

namespace vitrine {

template <typename E>
struct EnumName {
  E value;
  std::string_view name;
};

// The value named `name`; throws OptionsError "unknown <what> '<name>' (valid: ...)".
template <typename E, std::size_t N>
E ParseEnum(const std::array<EnumName<E>, N>& table, std::string_view name, std::string_view what) {
  std::string valid;
  for (const auto& e : table) {
    if (e.name == name) return e.value;
    valid += (valid.empty() ? "" : ", ") + std::string(e.name);
  }
  throw OptionsError(fmt::format("unknown {} '{}' (valid: {})", what, name, valid));
}

// The name of `value` ("?" for a value missing from the table).
template <typename E, std::size_t N>
std::string EnumToString(const std::array<EnumName<E>, N>& table, E value) {
  for (const auto& e : table) {
    if (e.value == value) return std::string(e.name);
  }
  return "?";
}

}  // namespace vitrine
