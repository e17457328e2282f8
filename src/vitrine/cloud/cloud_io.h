#pragma once
// Cloud and mesh files by extension (what `vitrine reconstruct`, `filter` and `mesh` use):
//   clouds: .ply (ply_io.h), .pcd (pcd_io.h), .glb (gltf_io.h, write only: POINTS primitive)
//   meshes: .ply, .glb (optionally Draco-compressed)
//   textured meshes (texture_atlas.h): .glb (atlas embedded), .obj + .mtl and .ply (MeshLab
//   convention), the last two with the atlas as <stem>_texture.png beside
// Extensions are matched case-insensitively; anything else throws OptionsError naming the file.
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct TexturedMesh;

enum class FileFormat { kPly, kPcd, kGlb, kObj };

// The format of `path` among `allowed` ("use a .ply or .pcd file name" otherwise).
FileFormat FormatFromExtension(const fs::path& path, std::initializer_list<FileFormat> allowed);

struct CloudFileOptions {
  bool ascii = false;  // ASCII PLY / PCD instead of binary
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();  // .pcd: the VIEWPOINT (sensor position)
};

void WriteCloudFile(const fs::path& path, const PointCloud& cloud, const CloudFileOptions& options = {});
// .ply or .pcd.
PointCloud ReadCloudFile(const fs::path& path);

struct MeshFileOptions {
  bool ascii = false;  // ASCII PLY
  GlbOptions glb;      // .glb: Draco etc. (glb.draco with .ply throws OptionsError)
};

void WriteMeshFile(const fs::path& path, const TriangleMesh& mesh, const MeshFileOptions& options = {});
// .glb, .obj or .ply (glb.draco with .obj/.ply throws OptionsError).
void WriteTexturedMeshFile(const fs::path& path, const TexturedMesh& mesh, const MeshFileOptions& options = {});
// .ply or .glb, textured when the file is (otherwise the result has no uvs/atlas).
TexturedMesh ReadTexturedMeshFile(const fs::path& path);

}  // namespace vitrine::cloud
