#include "vitrine/cloud/gltf_io.h"

#include <fmt/format.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

constexpr std::uint32_t kMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kJsonChunk = 0x4E4F534A;
constexpr std::uint32_t kBinChunk = 0x004E4942;
constexpr int kFloat = 5126, kUnsignedByte = 5121, kUnsignedInt = 5125;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

std::size_t Pad4(std::size_t n) { return (n + 3) & ~std::size_t{3}; }

void WriteU32(std::ofstream& out, std::uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); }

void WriteGlbImpl(const fs::path& path, const std::vector<Eigen::Vector3f>& pos, const std::vector<Eigen::Vector3f>& nrm,
                  const std::vector<Rgb>& col, const std::vector<std::array<std::uint32_t, 3>>* tris) {
  if (pos.empty()) throw InputError(path.string(), "nothing to export: no vertices");
  if (tris && tris->empty()) throw InputError(path.string(), "nothing to export: the mesh has no triangles");
  if (pos.size() > 0xFFFFFFFFull / 12) throw InputError(path.string(), "too many vertices for glTF");
  const std::size_t n = pos.size();
  nlohmann::json j;
  j["asset"] = {{"version", "2.0"}, {"generator", "vitrine"}};
  j["scene"] = 0;
  j["scenes"] = nlohmann::json::array({{{"nodes", {0}}}});
  j["nodes"] = nlohmann::json::array({{{"mesh", 0}}});
  nlohmann::json views = nlohmann::json::array(), accessors = nlohmann::json::array(), attributes;
  std::size_t offset = 0;
  auto add_view = [&](std::size_t bytes, int target) {
    views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}, {"target", target}});
    offset += Pad4(bytes);
    return static_cast<int>(views.size()) - 1;
  };
  // POSITION with exact min/max of the float data.
  Eigen::Vector3f lo = pos[0], hi = pos[0];
  for (const auto& p : pos) {
    if (!p.allFinite()) throw InputError(path.string(), "non-finite vertex position");
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  accessors.push_back({{"bufferView", add_view(n * 12, kArrayBuffer)},
                       {"componentType", kFloat},
                       {"count", n},
                       {"type", "VEC3"},
                       {"min", {lo.x(), lo.y(), lo.z()}},
                       {"max", {hi.x(), hi.y(), hi.z()}}});
  attributes["POSITION"] = accessors.size() - 1;
  if (!nrm.empty()) {
    accessors.push_back({{"bufferView", add_view(n * 12, kArrayBuffer)}, {"componentType", kFloat}, {"count", n},
                         {"type", "VEC3"}});
    attributes["NORMAL"] = accessors.size() - 1;
  }
  if (!col.empty()) {
    accessors.push_back({{"bufferView", add_view(n * 4, kArrayBuffer)},
                         {"componentType", kUnsignedByte},
                         {"normalized", true},
                         {"count", n},
                         {"type", "VEC4"}});
    attributes["COLOR_0"] = accessors.size() - 1;
  }
  nlohmann::json primitive = {{"attributes", attributes}};
  if (tris) {
    std::uint32_t imin = 0xFFFFFFFFu, imax = 0;
    for (const auto& t : *tris) {
      for (auto v : t) {
        if (v >= n) throw InputError(path.string(), fmt::format("triangle index {} out of {} vertices", v, n));
        imin = std::min(imin, v);
        imax = std::max(imax, v);
      }
    }
    accessors.push_back({{"bufferView", add_view(tris->size() * 12, kElementArrayBuffer)},
                         {"componentType", kUnsignedInt},
                         {"count", tris->size() * 3},
                         {"type", "SCALAR"},
                         {"min", {imin}},
                         {"max", {imax}}});
    primitive["indices"] = accessors.size() - 1;
    primitive["mode"] = 4;  // TRIANGLES
  } else {
    primitive["mode"] = 0;  // POINTS
  }
  j["meshes"] = nlohmann::json::array({{{"primitives", {primitive}}}});
  j["accessors"] = accessors;
  j["bufferViews"] = views;
  j["buffers"] = nlohmann::json::array({{{"byteLength", offset}}});
  std::string json = j.dump();
  json.resize(Pad4(json.size()), ' ');
  const std::uint64_t total = 12 + 8 + json.size() + 8 + offset;
  if (total > 0xFFFFFFFFull) throw InputError(path.string(), "model too large for one GLB file (4 GiB)");

  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string(), "cannot open for writing");
    WriteU32(out, kMagic);
    WriteU32(out, 2);
    WriteU32(out, static_cast<std::uint32_t>(total));
    WriteU32(out, static_cast<std::uint32_t>(json.size()));
    WriteU32(out, kJsonChunk);
    out.write(json.data(), static_cast<std::streamsize>(json.size()));
    WriteU32(out, static_cast<std::uint32_t>(offset));
    WriteU32(out, kBinChunk);
    const char zeros[4] = {0, 0, 0, 0};
    auto pad = [&](std::size_t bytes) { out.write(zeros, static_cast<std::streamsize>(Pad4(bytes) - bytes)); };
    out.write(reinterpret_cast<const char*>(pos.data()), static_cast<std::streamsize>(n * 12));
    if (!nrm.empty()) {
      // The validator requires unit normals: renormalise, and give degenerate ones +z.
      std::vector<Eigen::Vector3f> chunk;
      for (std::size_t i = 0; i < n; i += 65536) {
        chunk.assign(nrm.begin() + i, nrm.begin() + std::min(n, i + 65536));
        for (auto& v : chunk) {
          const float len = v.norm();
          v = (len > 1e-12f && std::isfinite(len)) ? Eigen::Vector3f(v / len) : Eigen::Vector3f(0, 0, 1);
        }
        out.write(reinterpret_cast<const char*>(chunk.data()), static_cast<std::streamsize>(chunk.size() * 12));
      }
    }
    if (!col.empty()) {
      std::vector<std::uint8_t> rgba;
      for (std::size_t i = 0; i < n; i += 65536) {
        const std::size_t e = std::min(n, i + 65536);
        rgba.resize((e - i) * 4);
        for (std::size_t k = i; k < e; ++k) {
          std::uint8_t* p = &rgba[(k - i) * 4];
          p[0] = col[k].r;
          p[1] = col[k].g;
          p[2] = col[k].b;
          p[3] = 255;
        }
        out.write(reinterpret_cast<const char*>(rgba.data()), static_cast<std::streamsize>(rgba.size()));
      }
    }
    if (tris) {
      out.write(reinterpret_cast<const char*>(tris->data()), static_cast<std::streamsize>(tris->size() * 12));
    }
    pad(0);
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

}  // namespace

void WriteGlb(const fs::path& path, const TriangleMesh& mesh) {
  mesh.Check(path.string());
  WriteGlbImpl(path, mesh.vertices, mesh.normals, mesh.colors, &mesh.triangles);
}

void WriteGlb(const fs::path& path, const PointCloud& cloud) {
  cloud.Check(path.string());
  WriteGlbImpl(path, cloud.points, cloud.normals, cloud.colors, nullptr);
}

}  // namespace vitrine::cloud
