#pragma once
// glTF 2.0 binary (.glb) export of meshes and point clouds, written by our own
// small writer (spec: https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html).
// One mesh, one node, one scene. Attributes: POSITION (float, with exact
// accessor min/max), NORMAL (unit float, when present), COLOR_0 (normalised
// unsigned byte RGBA, when present); triangles use uint32 indices, clouds use
// mode POINTS. Chunks and buffer views are 4-byte aligned. The BIN chunk is
// streamed from the arrays (no second copy) into a temporary file that replaces
// `path` only when complete. Opens in three.js, Blender and the Khronos validator.
#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

// Throws InputError for an empty or inconsistent mesh/cloud.
void WriteGlb(const fs::path& path, const TriangleMesh& mesh);
void WriteGlb(const fs::path& path, const PointCloud& cloud);

}  // namespace vitrine::cloud
