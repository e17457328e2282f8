// Classes of interest / mobility configuration (detect/classes), as YAML and as JSON.
#include "fuzz_util.h"
#include "vitrine/detect/classes.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  try {
    vitrine::detect::ParseClassConfig(text, "fuzz.yaml", false);
  } catch (const vitrine::InputError&) {
  }
  vitrine::detect::ParseClassConfig(text, "fuzz.json", true);
})
