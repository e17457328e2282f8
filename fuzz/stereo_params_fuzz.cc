// S-ELAS parameter YAML (stereo/s_elas, `stereo --params`).
#include "fuzz_util.h"
#include "vitrine/stereo/s_elas.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::stereo::SElasOptions options;
  vitrine::stereo::ParseParamsYaml(text, "fuzz.yaml", options);
})
