// PFM (core/image_io): disparity, ground truth and depth maps.
#include "fuzz_util.h"
#include "vitrine/core/image_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::ParsePfm(text, "fuzz.pfm"); })
