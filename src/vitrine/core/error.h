#pragma once
// Error types shared by every module. Vitrine reports failures by exception:
// algorithms throw, the CLI catches at the top, prints the message and exits != 0.
#include <stdexcept>
#include <string>
#include <string_view>

namespace vitrine {

// Base of every error Vitrine throws on purpose.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad input data: missing/unreadable/corrupt file, wrong size, malformed content.
// The message always starts with the input's name (usually a path).
class InputError : public Error {
 public:
  InputError(std::string_view input, std::string_view problem);
  const std::string& input() const { return input_; }

 private:
  std::string input_;
};

// Invalid options / parameters (from Options::Check()).
class OptionsError : public Error {
 public:
  using Error::Error;
};

// Collects problems found while checking options, then throws them all at once.
class ProblemList {
 public:
  explicit ProblemList(std::string_view what) : what_(what) {}
  // Records `problem` when `condition` is false.
  void Require(bool condition, std::string_view problem);
  bool empty() const { return problems_.empty(); }
  // Throws OptionsError listing every problem; does nothing when there are none.
  void ThrowIfAny() const;

 private:
  std::string what_;
  std::string problems_;
  int count_ = 0;
};

}  // namespace vitrine
