#include "vitrine/cloud/cloud_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>

#include "vitrine/cloud/obj_io.h"
#include "vitrine/cloud/pcd_io.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

const char* Name(FileFormat f) {
  switch (f) {
    case FileFormat::kPly: return ".ply";
    case FileFormat::kPcd: return ".pcd";
    case FileFormat::kGlb: return ".glb";
    case FileFormat::kObj: return ".obj";
  }
  return "?";
}

}  // namespace

FileFormat FormatFromExtension(const fs::path& path, std::initializer_list<FileFormat> allowed) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (FileFormat f : allowed) {
    if (ext == Name(f)) return f;
  }
  std::string list;
  for (FileFormat f : allowed) {
    if (!list.empty()) list += f == *(allowed.end() - 1) ? " or " : ", ";
    list += Name(f);
  }
  throw OptionsError(fmt::format("{}: use a {} file name", path.string(), list));
}

void WriteCloudFile(const fs::path& path, const PointCloud& cloud, const CloudFileOptions& options) {
  switch (FormatFromExtension(path, {FileFormat::kPly, FileFormat::kPcd, FileFormat::kGlb})) {
    case FileFormat::kPly: WritePly(path, cloud, !options.ascii); break;
    case FileFormat::kPcd: {
      PcdWriteOptions o;
      o.binary = !options.ascii;
      o.viewpoint = options.viewpoint;
      WritePcd(path, cloud, o);
      break;
    }
    case FileFormat::kGlb: WriteGlb(path, cloud); break;
    case FileFormat::kObj: break;  // not allowed above
  }
}

PointCloud ReadCloudFile(const fs::path& path) {
  if (FormatFromExtension(path, {FileFormat::kPly, FileFormat::kPcd}) == FileFormat::kPcd) return ReadPcd(path);
  return ReadPly(path);
}

void WriteMeshFile(const fs::path& path, const TriangleMesh& mesh, const MeshFileOptions& options) {
  if (FormatFromExtension(path, {FileFormat::kGlb, FileFormat::kPly}) == FileFormat::kGlb) {
    WriteGlb(path, mesh, options.glb);
  } else {
    if (options.glb.draco) throw OptionsError(fmt::format("{}: Draco compression needs a .glb file", path.string()));
    WritePly(path, mesh, !options.ascii);
  }
}

void WriteTexturedMeshFile(const fs::path& path, const TexturedMesh& mesh, const MeshFileOptions& options) {
  const FileFormat format = FormatFromExtension(path, {FileFormat::kGlb, FileFormat::kObj, FileFormat::kPly});
  if (format != FileFormat::kGlb && options.glb.draco) {
    throw OptionsError(fmt::format("{}: Draco compression needs a .glb file", path.string()));
  }
  switch (format) {
    case FileFormat::kGlb: WriteGlb(path, mesh, options.glb); break;
    case FileFormat::kObj: WriteObj(path, mesh); break;
    default: WritePly(path, mesh, !options.ascii); break;
  }
}

TexturedMesh ReadTexturedMeshFile(const fs::path& path) {
  if (FormatFromExtension(path, {FileFormat::kPly, FileFormat::kGlb}) == FileFormat::kGlb) return ReadGlbMesh(path);
  return ReadPlyTexturedMesh(path);
}

}  // namespace vitrine::cloud
