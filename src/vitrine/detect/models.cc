#include "vitrine/detect/models.h"

#include <cstdlib>

namespace vitrine::detect {

std::filesystem::path DefaultModelDir() {
  if (const char* env = std::getenv("VITRINE_MODEL_DIR"); env && *env) return env;
  return std::filesystem::path(VITRINE_SOURCE_DIR) / "data" / "models";
}

DetectorOptions DefaultModelOptions() {
  DetectorOptions o;
  const auto dir = DefaultModelDir() / "yolo-fastest-1.1";
  o.darknet_cfg = dir / "yolo-fastest-1.1.cfg";
  o.darknet_weights = dir / "yolo-fastest-1.1.weights";
  return o;
}

}  // namespace vitrine::detect
