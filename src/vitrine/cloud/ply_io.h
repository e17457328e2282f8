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
//
// Textured meshes use MeshLab's convention: `comment TextureFile <png>` in the header and a
// per-face `property list uchar float texcoord` (u, v per corner, v pointing up as in OpenGL/OBJ);
// vertices are written once per input vertex (TexturedMesh::MergedVertexIndex).
#include <string>
#include <string_view>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct TexturedMesh;

void WritePly(const fs::path& path, const PointCloud& cloud, bool binary = true);
void WritePly(const fs::path& path, const TriangleMesh& mesh, bool binary = true);
// Also writes the atlas as AtlasImagePath(path) (texture_atlas.h), named in the header.
void WritePly(const fs::path& path, const TexturedMesh& mesh, bool binary = true);

// Vertices (positions, colours and normals when present) of a PLY file; faces are ignored.
PointCloud ReadPly(const fs::path& path);
// Vertices and faces of a PLY file (a file without faces gives a mesh without triangles).
TriangleMesh ReadPlyMesh(const fs::path& path);

// Parses PLY content held in memory; `name` is used in error messages.
TriangleMesh ParsePly(std::string_view content, const std::string& name);

// A PLY with per-face texcoords and a TextureFile comment as a textured mesh (vertices split
// per distinct UV, source_vertices = the file's vertex); a PLY without them gives the plain
// mesh (no uvs, no atlas). The texture file is read relative to the PLY's folder.
TexturedMesh ReadPlyTexturedMesh(const fs::path& path);
// The same, from the file's bytes (`name` in messages; the texture file is read from `base_dir`).
TexturedMesh ParsePlyTexturedMesh(std::string_view content, const std::string& name, const fs::path& base_dir);

}  // namespace vitrine::cloud
