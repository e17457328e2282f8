// COCO results JSON (eval/detection_coco): detections read by `detect-eval`.
#include "fuzz_util.h"
#include "vitrine/eval/detection_coco.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::eval::ParseCocoResults(text, "fuzz.json"); })
