// Detector model descriptions (detect/model_description: model.json). Referenced files are
// resolved beside a path that does not exist, so every field is parsed before the file check.
#include "fuzz_util.h"
#include "vitrine/detect/model_description.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::detect::DetectorOptions o = vitrine::detect::ParseModelDescription(text, "/nonexistent-fuzz-dir/model.json");
  o.Check();  // a description that parses must give valid options
})
