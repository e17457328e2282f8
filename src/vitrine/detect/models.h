#pragma once
// Where the model shipped with Vitrine lives, and detector options for it.
#include <filesystem>

#include "vitrine/detect/detector.h"

namespace vitrine::detect {

// data/models of the source tree, or $VITRINE_MODEL_DIR when set.
std::filesystem::path DefaultModelDir();

// Yolo-Fastest 1.1 (320x320, COCO-80, public domain), shipped in data/models/yolo-fastest-1.1/.
DetectorOptions DefaultModelOptions();

}  // namespace vitrine::detect
