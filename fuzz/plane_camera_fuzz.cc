// Camera-to-plane JSON (pose/plane_camera_io).
#include "fuzz_util.h"
#include "vitrine/pose/plane_camera_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::pose::ParsePlaneCamera(text, "fuzz.json"); })
