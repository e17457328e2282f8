#include "vitrine/cloud/gltf_io.h"

#include <fmt/format.h>

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>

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

// The GLB container: header, JSON chunk (padded with spaces), BIN chunk of `bin_bytes`
// (a multiple of 4) whose content `write_bin` streams; written atomically.
void WriteGlbContainer(const fs::path& path, const nlohmann::json& j, std::size_t bin_bytes,
                       const std::function<void(std::ofstream&)>& write_bin) {
  std::string json = j.dump();
  json.resize(Pad4(json.size()), ' ');
  const std::uint64_t total = 12 + 8 + json.size() + 8 + bin_bytes;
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
    WriteU32(out, static_cast<std::uint32_t>(bin_bytes));
    WriteU32(out, kBinChunk);
    write_bin(out);
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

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
  WriteGlbContainer(path, j, offset, [&](std::ofstream& out) {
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
  });
}

// Adds a float/uint8 vertex attribute to a Draco mesh (one value per point) and returns its unique id.
template <typename T>
std::uint32_t AddDracoAttribute(draco::Mesh& dm, draco::GeometryAttribute::Type type, int components,
                                draco::DataType data_type, bool normalized, const T* values, std::size_t count) {
  draco::GeometryAttribute ga;
  ga.Init(type, nullptr, static_cast<std::uint8_t>(components), data_type, normalized,
          static_cast<int64_t>(draco::DataTypeLength(data_type)) * components, 0);
  const int id = dm.AddAttribute(ga, /*identity_mapping=*/true, static_cast<draco::AttributeValueIndex::ValueType>(count));
  draco::PointAttribute* pa = dm.attribute(id);
  for (std::size_t i = 0; i < count; ++i) {
    pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)), values + i * components);
  }
  return pa->unique_id();
}

void WriteDracoGlb(const fs::path& path, const TriangleMesh& mesh, const GlbOptions& options) {
  if (mesh.vertices.empty() || mesh.triangles.empty()) {
    throw InputError(path.string(), "nothing to export: the mesh has no triangles");
  }
  const std::size_t n = mesh.vertices.size();
  if (n > 0x7FFFFFFFull) throw InputError(path.string(), "too many vertices for Draco");
  draco::Mesh dm;
  dm.set_num_points(static_cast<draco::PointIndex::ValueType>(n));
  std::vector<float> flat(n * 3);
  for (std::size_t i = 0; i < n; ++i) std::memcpy(&flat[i * 3], mesh.vertices[i].data(), 12);
  const std::uint32_t pos_id =
      AddDracoAttribute(dm, draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32, false, flat.data(), n);
  std::optional<std::uint32_t> nrm_id, col_id;
  if (!mesh.normals.empty()) {
    // Draco's octahedral normal coding needs unit vectors (as the validator does): renormalise,
    // degenerate ones become +z.
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f& v = mesh.normals[i];
      const float len = v.norm();
      const Eigen::Vector3f u = (len > 1e-12f && std::isfinite(len)) ? Eigen::Vector3f(v / len) : Eigen::Vector3f(0, 0, 1);
      std::memcpy(&flat[i * 3], u.data(), 12);
    }
    nrm_id = AddDracoAttribute(dm, draco::GeometryAttribute::NORMAL, 3, draco::DT_FLOAT32, false, flat.data(), n);
  }
  if (!mesh.colors.empty()) {
    static_assert(sizeof(Rgb) == 3, "Rgb must be three packed bytes");
    col_id = AddDracoAttribute(dm, draco::GeometryAttribute::COLOR, 3, draco::DT_UINT8, true,
                               reinterpret_cast<const std::uint8_t*>(mesh.colors.data()), n);
  }
  flat = {};
  dm.SetNumFaces(mesh.triangles.size());
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    dm.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)),
               {draco::PointIndex(t[0]), draco::PointIndex(t[1]), draco::PointIndex(t[2])});
  }

  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.position_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, options.normal_bits);
  const int speed = 10 - options.compression_level;
  encoder.SetSpeedOptions(speed, speed);
  encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
  draco::EncoderBuffer encoded;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &encoded);
  if (!status.ok()) throw InputError(path.string(), fmt::format("Draco encoding failed: {}", status.error_msg_string()));

  // Edgebreaker may split non-manifold vertices and drops unused ones: take the counts and the
  // exact POSITION bounds from the stream as a decoder will see it.
  draco::DecoderBuffer in;
  in.Init(encoded.data(), encoded.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  if (!decoded.ok()) {
    throw InputError(path.string(), fmt::format("Draco stream does not decode: {}", decoded.status().error_msg_string()));
  }
  const std::unique_ptr<draco::Mesh> back = std::move(decoded).value();
  const draco::PointAttribute* bp = back->GetAttributeByUniqueId(pos_id);
  if (!bp || back->num_points() == 0 || back->num_faces() == 0) throw InputError(path.string(), "Draco stream lost the mesh");
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity()), hi = -lo;
  for (draco::PointIndex i(0); i < back->num_points(); ++i) {
    float v[3];
    bp->GetMappedValue(i, v);
    lo = lo.cwiseMin(Eigen::Vector3f(v[0], v[1], v[2]));
    hi = hi.cwiseMax(Eigen::Vector3f(v[0], v[1], v[2]));
  }
  const std::size_t points = back->num_points(), faces = back->num_faces();

  nlohmann::json j;
  j["asset"] = {{"version", "2.0"}, {"generator", "vitrine"}};
  j["extensionsUsed"] = {"KHR_draco_mesh_compression"};
  j["extensionsRequired"] = {"KHR_draco_mesh_compression"};
  j["scene"] = 0;
  j["scenes"] = nlohmann::json::array({{{"nodes", {0}}}});
  j["nodes"] = nlohmann::json::array({{{"mesh", 0}}});
  nlohmann::json accessors = nlohmann::json::array(), attributes, draco_attributes;
  accessors.push_back({{"componentType", kFloat},
                       {"count", points},
                       {"type", "VEC3"},
                       {"min", {lo.x(), lo.y(), lo.z()}},
                       {"max", {hi.x(), hi.y(), hi.z()}}});
  attributes["POSITION"] = 0;
  draco_attributes["POSITION"] = pos_id;
  if (nrm_id) {
    accessors.push_back({{"componentType", kFloat}, {"count", points}, {"type", "VEC3"}});
    attributes["NORMAL"] = accessors.size() - 1;
    draco_attributes["NORMAL"] = *nrm_id;
  }
  if (col_id) {
    accessors.push_back({{"componentType", kUnsignedByte}, {"normalized", true}, {"count", points}, {"type", "VEC3"}});
    attributes["COLOR_0"] = accessors.size() - 1;
    draco_attributes["COLOR_0"] = *col_id;
  }
  accessors.push_back({{"componentType", kUnsignedInt}, {"count", faces * 3}, {"type", "SCALAR"}});
  nlohmann::json primitive = {{"attributes", attributes},
                              {"indices", accessors.size() - 1},
                              {"mode", 4},
                              {"extensions",
                               {{"KHR_draco_mesh_compression", {{"bufferView", 0}, {"attributes", draco_attributes}}}}}};
  j["meshes"] = nlohmann::json::array({{{"primitives", {primitive}}}});
  j["accessors"] = accessors;
  j["bufferViews"] = nlohmann::json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", encoded.size()}}});
  const std::size_t bin = Pad4(encoded.size());
  j["buffers"] = nlohmann::json::array({{{"byteLength", bin}}});
  WriteGlbContainer(path, j, bin, [&](std::ofstream& out) {
    out.write(encoded.data(), static_cast<std::streamsize>(encoded.size()));
    const char zeros[4] = {0, 0, 0, 0};
    out.write(zeros, static_cast<std::streamsize>(bin - encoded.size()));
  });
}

}  // namespace

void GlbOptions::Check() const {
  ProblemList problems("glTF options");
  problems.Require(position_bits >= 1 && position_bits <= 30, "position_bits must be in [1, 30]");
  problems.Require(normal_bits >= 1 && normal_bits <= 30, "normal_bits must be in [1, 30]");
  problems.Require(compression_level >= 0 && compression_level <= 10, "compression_level must be in [0, 10]");
  problems.ThrowIfAny();
}

double DracoPositionTolerance(const TriangleMesh& mesh, int position_bits) {
  const Bounds b = mesh.ComputeBounds();
  if (b.empty()) return 0;
  const double range = (b.max - b.min).maxCoeff();
  return range / ((std::uint64_t{1} << position_bits) - 1) / 2;
}

void WriteGlb(const fs::path& path, const TriangleMesh& mesh, const GlbOptions& options) {
  options.Check();
  mesh.Check(path.string());
  if (options.draco) {
    WriteDracoGlb(path, mesh, options);
  } else {
    WriteGlbImpl(path, mesh.vertices, mesh.normals, mesh.colors, &mesh.triangles);
  }
}

void WriteGlb(const fs::path& path, const PointCloud& cloud) {
  cloud.Check(path.string());
  WriteGlbImpl(path, cloud.points, cloud.normals, cloud.colors, nullptr);
}

}  // namespace vitrine::cloud
