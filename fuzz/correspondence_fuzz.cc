// Image -> floor correspondence CSV (mapping/correspondence).
#include "fuzz_util.h"
#include "vitrine/mapping/correspondence.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  const auto data = vitrine::mapping::ParseCorrespondencesCsv(text, "fuzz.csv");
  vitrine::mapping::RequireNonDegenerate(data, 4, "fuzz.csv");
})
