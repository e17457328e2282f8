// COCO instances JSON (eval/detection_coco): ground truth of `detect-eval` and `dataset`.
#include "fuzz_util.h"
#include "vitrine/eval/detection_coco.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::eval::ParseCocoDataset(text, "fuzz.json"); })
