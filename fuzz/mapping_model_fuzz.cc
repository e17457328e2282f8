// Saved mapping models (mapping/mapping_model JSON): loaded, then asked for one prediction.
#include "fuzz_util.h"
#include "vitrine/mapping/mapping_model.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  const auto model = vitrine::mapping::ParseMappingModel(text, "fuzz.json");
  model->Predict(Eigen::Vector2d(320, 240));
})
