#pragma once
// Cloud and mesh files by extension (what `vitrine reconstruct`, `filter` and `mesh` use):
//   clouds: .ply (ply_io.h), .pcd (pcd_io.h), .glb (gltf_io.h, write only: POINTS primitive)
//   meshes: .ply, .glb (optionally Draco-compressed)
// Extensions are matched case-insensitively; anything else throws OptionsError naming the file.
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

enum class FileFormat { kPly, kPcd, kGlb };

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

}  // namespace vitrine::cloud
