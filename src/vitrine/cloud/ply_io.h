#pragma once
// PLY import/export (Stanford polygon format, http://paulbourke.net/dataformats/ply/).
//
// Writing streams the data in chunks (no second copy of a large cloud) into a
// temporary file that is renamed over the target only when complete (atomic).
// Layout written: vertex {float x,y,z; [float nx,ny,nz]; [uchar red,green,blue]},
// face {list uchar int vertex_indices} — what Open3D, MeshLab, Blender and CloudCompare read.
// Reading accepts ascii, binary_little_endian and binary_big_endian, any scalar
// type for the known properties, extra properties and elements (skipped), and
// polygon faces (fan-triangulated). Malformed files throw InputError naming the file.
#include <string>
#include <string_view>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

void WritePly(const fs::path& path, const PointCloud& cloud, bool binary = true);
void WritePly(const fs::path& path, const TriangleMesh& mesh, bool binary = true);

// Vertices (positions, colours and normals when present) of a PLY file; faces are ignored.
PointCloud ReadPly(const fs::path& path);
// Vertices and faces of a PLY file (a file without faces gives a mesh without triangles).
TriangleMesh ReadPlyMesh(const fs::path& path);

// Parses PLY content held in memory; `name` is used in error messages.
TriangleMesh ParsePly(std::string_view content, const std::string& name);

}  // namespace vitrine::cloud
