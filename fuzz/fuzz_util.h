#pragma once
// Shared by every libFuzzer harness: the input bytes as text, and the one outcome a parser may
// have besides success, InputError (a malformed file). Any other exception escapes
// LLVMFuzzerTestOneInput, so libFuzzer reports it as a crash ("deadly signal" after terminate)
// and saves the input; ASan/UBSan reports, leaks and time-outs are findings too.
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "vitrine/core/error.h"

namespace vitrine::fuzz {

// Silences warnings the parsers log for unusual-but-accepted input (they would flood the run).
inline void QuietLogs() { spdlog::set_level(spdlog::level::off); }

inline std::string Bytes(const std::uint8_t* data, std::size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

// Runs `parse` on the input; InputError is the expected refusal of bad input.
template <typename F>
int Run(const std::uint8_t* data, std::size_t size, F&& parse) {
  const std::string text = Bytes(data, size);
  try {
    parse(text);
  } catch (const vitrine::InputError&) {
  }
  return 0;
}

}  // namespace vitrine::fuzz

// Defines LLVMFuzzerInitialize (logs off) and LLVMFuzzerTestOneInput around `body`, a lambda
// taking `const std::string& text` (variadic: the lambda may hold commas).
#define VITRINE_FUZZ_TARGET(...)                                                         \
  extern "C" int LLVMFuzzerInitialize(int*, char***) {                                   \
    vitrine::fuzz::QuietLogs();                                                          \
    return 0;                                                                            \
  }                                                                                      \
  extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {    \
    return vitrine::fuzz::Run(data, size, __VA_ARGS__);                                  \
  }
