#include "vitrine/cloud/obj_io.h"

#include <fmt/format.h>

#include <fstream>
#include <iterator>

#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {

void WriteObj(const fs::path& path, const TexturedMesh& mesh) {
  mesh.Check(path.string());
  const fs::path image = AtlasImagePath(path);
  const fs::path mtl = path.parent_path() / (path.stem().string() + ".mtl");
  {
    const std::vector<std::uint8_t> png = EncodeAtlasPng(mesh.atlas);
    WriteFileAtomically(image, std::string(png.begin(), png.end()));
  }
  WriteFileAtomically(mtl, fmt::format("# written by vitrine\nnewmtl atlas\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
                                       "map_Kd {}\n", image.filename().string()));
  std::vector<std::uint32_t> first;
  const std::vector<std::uint32_t> merged = mesh.MergedVertexIndex(&first);
  const TriangleMesh& m = mesh.mesh;
  const bool has_n = !m.normals.empty();
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string(), "cannot open for writing");
    std::string buf;
    auto it = std::back_inserter(buf);
    auto flush = [&](bool force) {
      if (!force && buf.size() < (1u << 20)) return;
      out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
      if (!out) throw InputError(path.string(), "write failed (disk full?)");
      buf.clear();
    };
    fmt::format_to(it, "# written by vitrine: {} vertices, {} texture coordinates, {} triangles, atlas {}x{}\nmtllib {}\n",
                   first.size(), m.vertices.size(), m.triangles.size(), mesh.atlas.cols, mesh.atlas.rows,
                   mtl.filename().string());
    for (std::uint32_t v : first) {
      fmt::format_to(it, "v {} {} {}\n", m.vertices[v].x(), m.vertices[v].y(), m.vertices[v].z());
      flush(false);
    }
    if (has_n) {
      for (std::uint32_t v : first) {
        fmt::format_to(it, "vn {} {} {}\n", m.normals[v].x(), m.normals[v].y(), m.normals[v].z());
        flush(false);
      }
    }
    for (const auto& uv : mesh.uvs) {
      fmt::format_to(it, "vt {} {}\n", uv.x(), 1.0f - uv.y());  // OBJ's v points up
      flush(false);
    }
    buf += "usemtl atlas\n";
    for (const auto& t : m.triangles) {
      buf += 'f';
      for (std::uint32_t v : t) {
        if (has_n) {
          fmt::format_to(it, " {}/{}/{}", merged[v] + 1, v + 1, merged[v] + 1);
        } else {
          fmt::format_to(it, " {}/{}", merged[v] + 1, v + 1);
        }
      }
      buf += '\n';
      flush(false);
    }
    flush(true);
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

}  // namespace vitrine::cloud
