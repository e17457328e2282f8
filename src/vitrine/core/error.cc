#include "vitrine/core/error.h"

#include <fmt/format.h>

namespace vitrine {

InputError::InputError(std::string_view input, std::string_view problem)
    : Error(fmt::format("{}: {}", input, problem)), input_(input) {}

void ProblemList::Require(bool condition, std::string_view problem) {
  if (condition) return;
  problems_ += fmt::format("\n  - {}", problem);
  ++count_;
}

void ProblemList::ThrowIfAny() const {
  if (count_ == 0) return;
  throw OptionsError(fmt::format("invalid {} ({} problem{}):{}", what_, count_, count_ == 1 ? "" : "s", problems_));
}

}  // namespace vitrine
