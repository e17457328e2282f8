// Stereo calibration YAML/JSON (core/stereo_calibration, read with yaml-cpp; XML is refused): what `rectify`, `stereo` and
// `reconstruct` read.
#include "fuzz_util.h"
#include "vitrine/core/stereo_calibration.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::ParseStereoCalibration(text, "fuzz.yaml"); })
