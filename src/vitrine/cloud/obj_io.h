#pragma once
// Wavefront OBJ export of textured meshes (http://paulbourke.net/dataformats/obj/), the
// textured-mesh format most tools read (MeshLab, Blender, CloudCompare, Open3D):
//   <name>.obj          v (once per input vertex), vn (when there are normals), vt (u, v up),
//                       usemtl, f v/vt[/vn] with 1-based indices
//   <name>.mtl          one material whose map_Kd is the atlas (Kd 1, no specular)
//   <name>_texture.png  the atlas (AtlasImagePath, texture_atlas.h)
// Each file is written atomically (image, then material, then the OBJ, streamed in chunks).
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct TexturedMesh;

// Throws InputError unless mesh.Check() passes, or when a file cannot be written.
void WriteObj(const fs::path& path, const TexturedMesh& mesh);

}  // namespace vitrine::cloud
