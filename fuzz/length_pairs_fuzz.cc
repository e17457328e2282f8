// Length pairs CSV of `vitrine measure` (cloud/measure).
#include "fuzz_util.h"
#include "vitrine/cloud/measure.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::cloud::ParseLengthPairsCsv(text, "fuzz.csv"); })
