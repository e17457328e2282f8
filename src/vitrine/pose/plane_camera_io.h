#pragma once
// JSON file of a camera w.r.t. a plane (floor or table):
//   {"fx", "fy", "cx", "cy", "width", "height", "plane_from_camera": 16 numbers, row-major 4x4}
// plane frame: Z along the plane's normal towards the camera, plane at Z = 0.
#include <filesystem>
#include <string>

#include "vitrine/pose/yaw_estimator.h"

namespace vitrine::pose {

// Throws InputError naming the file: unreadable, malformed, non-orthonormal rotation,
// focal lengths <= 0.
PlaneCamera ReadPlaneCamera(const std::filesystem::path& path);
// The same, from the file's text (`name` is used in error messages).
PlaneCamera ParsePlaneCamera(const std::string& text, const std::string& name);
void WritePlaneCamera(const std::filesystem::path& path, const PlaneCamera& camera);

}  // namespace vitrine::pose
