#pragma once
// glTF 2.0 binary (.glb) export of meshes and point clouds, written by our own
// small writer (spec: https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html).
// One mesh, one node, one scene. Attributes: POSITION (float, with exact
// accessor min/max), NORMAL (unit float, when present), COLOR_0 (normalised
// unsigned byte RGBA, when present); triangles use uint32 indices, clouds use
// mode POINTS. Chunks and buffer views are 4-byte aligned. The BIN chunk is
// streamed from the arrays (no second copy) into a temporary file that replaces
// `path` only when complete. Opens in three.js, Blender and the Khronos validator.
//
// With GlbOptions::draco, a mesh is written with KHR_draco_mesh_compression
// (https://github.com/KhronosGroup/glTF/tree/main/extensions/2.0/Khronos/KHR_draco_mesh_compression):
// the BIN chunk holds one Draco (edgebreaker) bitstream, the accessors carry no bufferView, and the
// extension is listed in extensionsRequired (there is no uncompressed fallback). Positions are
// quantised to `position_bits` over the largest side of the bounding box, so each coordinate moves
// by at most that side / (2^bits - 1) / 2; accessor counts and POSITION min/max are those of the
// bitstream decoded back with Draco's decoder. Draco builds its own copy of the mesh in memory.
//
// A textured mesh (texture_atlas.h) is written with TEXCOORD_0 (float; Draco-quantised to
// `texcoord_bits` when compressed) and its atlas embedded as PNG (a bufferView image, mimeType
// image/png) behind one texture/sampler (linear, mipmapped, clamp-to-edge) and one material
// (baseColorTexture, metallic 0, roughness 1). Vertex colours are left out: glTF multiplies
// COLOR_0 into the base colour, which would darken the texture.
//
// ReadGlbMesh reads such files back (ours, or others with one triangle primitive: float
// positions/normals/texcoords, normalised or float colours, any index type, Draco, an embedded
// or relative-file base-colour image); node transforms are ignored.
#include <string>
#include <string_view>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct TexturedMesh;

struct GlbOptions {
  bool draco = false;      // KHR_draco_mesh_compression (meshes only: viewers decode triangles only)
  int position_bits = 14;  // Draco quantisation of POSITION (1..30); colours stay exact 8-bit
  int normal_bits = 10;    // and of NORMAL (octahedral, 1..30)
  int compression_level = 7;  // 0 (fastest) .. 10 (smallest); Draco's speed = 10 - level
  int texcoord_bits = 16;  // and of TEXCOORD_0 (1..30): 16 bits move a UV by < 0.03 texel of a 4096 atlas
  void Check() const;
};

// Largest error Draco's position quantisation can add to a coordinate of `mesh`.
double DracoPositionTolerance(const TriangleMesh& mesh, int position_bits);

// Throws InputError for an empty or inconsistent mesh/cloud.
void WriteGlb(const fs::path& path, const TriangleMesh& mesh, const GlbOptions& options = {});
void WriteGlb(const fs::path& path, const PointCloud& cloud);
// Throws InputError unless mesh.Check() passes.
void WriteGlb(const fs::path& path, const TexturedMesh& mesh, const GlbOptions& options = {});

// The first mesh's triangle primitive; the result has no uvs/atlas when the file has no texture.
// Throws InputError naming the file when it is not a GLB or holds something this reader skips.
TexturedMesh ReadGlbMesh(const fs::path& path);
// The same, from the file's bytes (`name` in messages; a texture file is looked up in `base_dir`).
TexturedMesh ParseGlbMesh(std::string_view data, const std::string& name, const fs::path& base_dir);

}  // namespace vitrine::cloud
