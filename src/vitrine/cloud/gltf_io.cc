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
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "vitrine/cloud/texture_atlas.h"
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

// TEXCOORD_0 and the PNG of a textured mesh.
struct GlbTexture {
  const std::vector<Eigen::Vector2f>* uvs = nullptr;
  std::vector<std::uint8_t> png;
};

// One image (in bufferView `image_view`), sampler, texture and material, used by `primitive`.
void AddTextureJson(nlohmann::json& j, nlohmann::json& primitive, int image_view) {
  constexpr int kLinear = 9729, kLinearMipmapLinear = 9987, kClampToEdge = 33071;
  j["images"] = nlohmann::json::array({{{"bufferView", image_view}, {"mimeType", "image/png"}}});
  j["samplers"] = nlohmann::json::array(
      {{{"magFilter", kLinear}, {"minFilter", kLinearMipmapLinear}, {"wrapS", kClampToEdge}, {"wrapT", kClampToEdge}}});
  j["textures"] = nlohmann::json::array({{{"sampler", 0}, {"source", 0}}});
  // A scan's colours are albedo with the light baked in: not metallic, fully rough.
  j["materials"] = nlohmann::json::array(
      {{{"name", "texture atlas"},
        {"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}, {"metallicFactor", 0.0}, {"roughnessFactor", 1.0}}}}});
  primitive["material"] = 0;
}

void WriteGlbImpl(const fs::path& path, const std::vector<Eigen::Vector3f>& pos, const std::vector<Eigen::Vector3f>& nrm,
                  const std::vector<Rgb>& col, const std::vector<std::array<std::uint32_t, 3>>* tris,
                  const GlbTexture* tex = nullptr) {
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
    views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}});
    if (target) views.back()["target"] = target;  // none for images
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
  if (tex) {
    accessors.push_back({{"bufferView", add_view(n * 8, kArrayBuffer)}, {"componentType", kFloat}, {"count", n},
                         {"type", "VEC2"}});
    attributes["TEXCOORD_0"] = accessors.size() - 1;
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
  if (tex) AddTextureJson(j, primitive, add_view(tex->png.size(), 0));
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
    if (tex) {
      static_assert(sizeof(Eigen::Vector2f) == 8, "UVs must be two packed floats");
      out.write(reinterpret_cast<const char*>(tex->uvs->data()), static_cast<std::streamsize>(n * 8));
    }
    if (tris) {
      out.write(reinterpret_cast<const char*>(tris->data()), static_cast<std::streamsize>(tris->size() * 12));
    }
    if (tex) {
      out.write(reinterpret_cast<const char*>(tex->png.data()), static_cast<std::streamsize>(tex->png.size()));
      pad(tex->png.size());
    }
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

void WriteDracoGlb(const fs::path& path, const TriangleMesh& mesh, const GlbOptions& options, const GlbTexture* tex = nullptr) {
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
  std::optional<std::uint32_t> nrm_id, col_id, uv_id;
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
  if (tex) {
    uv_id = AddDracoAttribute(dm, draco::GeometryAttribute::TEX_COORD, 2, draco::DT_FLOAT32, false,
                              reinterpret_cast<const float*>(tex->uvs->data()), n);
  }
  if (!mesh.colors.empty() && !tex) {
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
  encoder.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, options.texcoord_bits);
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
  if (uv_id) {
    accessors.push_back({{"componentType", kFloat}, {"count", points}, {"type", "VEC2"}});
    attributes["TEXCOORD_0"] = accessors.size() - 1;
    draco_attributes["TEXCOORD_0"] = *uv_id;
  }
  accessors.push_back({{"componentType", kUnsignedInt}, {"count", faces * 3}, {"type", "SCALAR"}});
  nlohmann::json primitive = {{"attributes", attributes},
                              {"indices", accessors.size() - 1},
                              {"mode", 4},
                              {"extensions",
                               {{"KHR_draco_mesh_compression", {{"bufferView", 0}, {"attributes", draco_attributes}}}}}};
  nlohmann::json views = nlohmann::json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", encoded.size()}}});
  std::size_t bin = Pad4(encoded.size());
  if (tex) {
    views.push_back({{"buffer", 0}, {"byteOffset", bin}, {"byteLength", tex->png.size()}});
    AddTextureJson(j, primitive, 1);
    bin += Pad4(tex->png.size());
  }
  j["meshes"] = nlohmann::json::array({{{"primitives", {primitive}}}});
  j["accessors"] = accessors;
  j["bufferViews"] = views;
  j["buffers"] = nlohmann::json::array({{{"byteLength", bin}}});
  WriteGlbContainer(path, j, bin, [&](std::ofstream& out) {
    const char zeros[4] = {0, 0, 0, 0};
    out.write(encoded.data(), static_cast<std::streamsize>(encoded.size()));
    out.write(zeros, static_cast<std::streamsize>(Pad4(encoded.size()) - encoded.size()));
    if (tex) {
      out.write(reinterpret_cast<const char*>(tex->png.data()), static_cast<std::streamsize>(tex->png.size()));
      out.write(zeros, static_cast<std::streamsize>(Pad4(tex->png.size()) - tex->png.size()));
    }
  });
}

// ---------------------------------------------------------------- reading

struct GlbFile {
  nlohmann::json j;
  std::string_view bin;
};

GlbFile ParseGlbContainer(std::string_view data, const std::string& name) {
  auto u32 = [&](std::size_t at) {
    std::uint32_t v;
    std::memcpy(&v, data.data() + at, 4);
    return v;
  };
  if (data.size() < 20 || u32(0) != kMagic) throw InputError(name, "not a GLB file (no glTF magic)");
  if (u32(4) != 2) throw InputError(name, "only glTF 2.0 GLB files are read");
  const std::size_t json_len = u32(12);
  if (u32(16) != kJsonChunk || 20 + json_len > data.size()) throw InputError(name, "malformed JSON chunk");
  GlbFile f;
  try {
    f.j = nlohmann::json::parse(data.begin() + 20, data.begin() + 20 + static_cast<std::ptrdiff_t>(json_len));
  } catch (const std::exception& e) {
    throw InputError(name, fmt::format("JSON chunk does not parse: {}", e.what()));
  }
  const std::size_t bin_at = 20 + json_len;
  if (bin_at + 8 <= data.size() && u32(bin_at + 4) == kBinChunk) {
    const std::size_t len = u32(bin_at);
    if (bin_at + 8 + len > data.size()) throw InputError(name, "BIN chunk runs past the end of the file (truncated?)");
    f.bin = std::string_view(data.data() + bin_at + 8, len);
  }
  return f;
}

std::string_view ViewBytes(const GlbFile& f, std::size_t view, const std::string& name) {
  const auto& v = f.j.at("bufferViews").at(view);
  if (v.value("buffer", 0) != 0) throw InputError(name, "only the GLB's own buffer (0) is read");
  const std::size_t off = v.value("byteOffset", std::size_t{0}), len = v.at("byteLength").get<std::size_t>();
  if (off > f.bin.size() || len > f.bin.size() - off) throw InputError(name, fmt::format("bufferView {} lies beyond the BIN chunk", view));
  return f.bin.substr(off, len);
}

// Accessor values as doubles (normalised integers mapped to [0, 1]); `components` receives the
// number per element.
std::vector<double> ReadAccessor(const GlbFile& f, std::size_t index, int* components, const std::string& name) {
  const auto& a = f.j.at("accessors").at(index);
  const std::string type = a.at("type").get<std::string>();
  const int comps = type == "SCALAR" ? 1 : type == "VEC2" ? 2 : type == "VEC3" ? 3 : type == "VEC4" ? 4 : 0;
  if (comps == 0) throw InputError(name, fmt::format("accessor {}: type {} is not read", index, type));
  const int ctype = a.at("componentType").get<int>();
  const int size = ctype == 5120 || ctype == 5121 ? 1 : ctype == 5122 || ctype == 5123 ? 2 : ctype == 5125 || ctype == 5126 ? 4 : 0;
  if (size == 0) throw InputError(name, fmt::format("accessor {}: componentType {} is not valid", index, ctype));
  if (!a.contains("bufferView") || a.contains("sparse")) throw InputError(name, fmt::format("accessor {}: sparse or empty accessors are not read", index));
  const std::size_t view = a.at("bufferView").get<std::size_t>();
  const std::string_view bytes = ViewBytes(f, view, name);
  const std::size_t count = a.at("count").get<std::size_t>(), off = a.value("byteOffset", std::size_t{0});
  const std::size_t elem = static_cast<std::size_t>(comps) * size;
  const std::size_t stride = f.j["bufferViews"][view].value("byteStride", elem);
  if (count > 0 && (off > bytes.size() || (count - 1) > (bytes.size() - off) / std::max<std::size_t>(stride, 1) ||
                    off + (count - 1) * stride + elem > bytes.size())) {
    throw InputError(name, fmt::format("accessor {} runs past its bufferView", index));
  }
  const bool normalized = a.value("normalized", false);
  std::vector<double> out(count * comps);
  for (std::size_t i = 0; i < count; ++i) {
    const char* p = bytes.data() + off + i * stride;
    for (int c = 0; c < comps; ++c, p += size) {
      double v = 0;
      switch (ctype) {
        case 5120: { std::int8_t x; std::memcpy(&x, p, 1); v = normalized ? std::max(x / 127.0, -1.0) : x; break; }
        case 5121: { std::uint8_t x; std::memcpy(&x, p, 1); v = normalized ? x / 255.0 : x; break; }
        case 5122: { std::int16_t x; std::memcpy(&x, p, 2); v = normalized ? std::max(x / 32767.0, -1.0) : x; break; }
        case 5123: { std::uint16_t x; std::memcpy(&x, p, 2); v = normalized ? x / 65535.0 : x; break; }
        case 5125: { std::uint32_t x; std::memcpy(&x, p, 4); v = x; break; }
        default: { float x; std::memcpy(&x, p, 4); v = x; break; }
      }
      out[i * comps + c] = v;
    }
  }
  *components = comps;
  return out;
}

std::uint8_t UnitToByte(double v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v * 255.0), 0L, 255L)); }

TexturedMesh ParseGlbImpl(std::string_view data, const std::string& name, const fs::path& base_dir) {
  const GlbFile f = ParseGlbContainer(data, name);
  const auto& meshes = f.j.at("meshes");
  if (meshes.empty() || meshes[0].at("primitives").size() != 1) {
    throw InputError(name, "only files whose first mesh has exactly one primitive are read");
  }
  const auto& prim = meshes[0]["primitives"][0];
  const int mode = prim.value("mode", 4);
  if (mode != 4 && mode != 0) throw InputError(name, fmt::format("primitive mode {} is not read (triangles or points only)", mode));
  const auto& attrs = prim.at("attributes");
  TexturedMesh out;
  TriangleMesh& m = out.mesh;
  if (prim.contains("extensions") && prim["extensions"].contains("KHR_draco_mesh_compression")) {
    const auto& ext = prim["extensions"]["KHR_draco_mesh_compression"];
    const std::string_view bytes = ViewBytes(f, ext.at("bufferView").get<std::size_t>(), name);
    draco::DecoderBuffer in;
    in.Init(bytes.data(), bytes.size());
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&in);
    if (!decoded.ok()) throw InputError(name, fmt::format("Draco stream does not decode: {}", decoded.status().error_msg_string()));
    const std::unique_ptr<draco::Mesh> dm = std::move(decoded).value();
    const auto& ids = ext.at("attributes");
    auto attribute = [&](const char* key) -> const draco::PointAttribute* {
      return ids.contains(key) ? dm->GetAttributeByUniqueId(ids[key].get<std::uint32_t>()) : nullptr;
    };
    const draco::PointAttribute *pa = attribute("POSITION"), *na = attribute("NORMAL"), *ca = attribute("COLOR_0"),
                                *ta = attribute("TEXCOORD_0");
    if (!pa) throw InputError(name, "Draco stream has no POSITION");
    const std::size_t n = dm->num_points();
    for (draco::PointIndex i(0); i < dm->num_points(); ++i) {
      float v[4] = {0, 0, 0, 0};
      pa->ConvertValue<float>(pa->mapped_index(i), 3, v);
      m.vertices.emplace_back(v[0], v[1], v[2]);
      if (na) {
        na->ConvertValue<float>(na->mapped_index(i), 3, v);
        m.normals.emplace_back(v[0], v[1], v[2]);
      }
      if (ca) {
        ca->ConvertValue<float>(ca->mapped_index(i), 3, v);  // normalised: 0..1
        m.colors.push_back({UnitToByte(v[0]), UnitToByte(v[1]), UnitToByte(v[2])});
      }
      if (ta) {
        ta->ConvertValue<float>(ta->mapped_index(i), 2, v);
        out.uvs.emplace_back(v[0], v[1]);
      }
    }
    for (draco::FaceIndex fi(0); fi < dm->num_faces(); ++fi) {
      const auto& face = dm->face(fi);
      m.triangles.push_back({face[0].value(), face[1].value(), face[2].value()});
    }
    if (m.vertices.size() != n) throw InputError(name, "Draco stream is inconsistent");
  } else {
    int comps = 0;
    const std::vector<double> pos = ReadAccessor(f, attrs.at("POSITION").get<std::size_t>(), &comps, name);
    if (comps != 3) throw InputError(name, "POSITION must be VEC3");
    const std::size_t n = pos.size() / 3;
    for (std::size_t i = 0; i < n; ++i) m.vertices.emplace_back(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
    auto optional = [&](const char* key, int want_min, int want_max, std::vector<double>* values) {
      if (!attrs.contains(key)) return 0;
      const std::vector<double> v = ReadAccessor(f, attrs[key].get<std::size_t>(), &comps, name);
      if (comps < want_min || comps > want_max || v.size() != n * comps) {
        throw InputError(name, fmt::format("{} has the wrong type or count", key));
      }
      *values = v;
      return comps;
    };
    std::vector<double> v;
    if (optional("NORMAL", 3, 3, &v)) {
      for (std::size_t i = 0; i < n; ++i) m.normals.emplace_back(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    }
    if (const int c = optional("COLOR_0", 3, 4, &v)) {
      for (std::size_t i = 0; i < n; ++i) m.colors.push_back({UnitToByte(v[c * i]), UnitToByte(v[c * i + 1]), UnitToByte(v[c * i + 2])});
    }
    if (optional("TEXCOORD_0", 2, 2, &v)) {
      for (std::size_t i = 0; i < n; ++i) out.uvs.emplace_back(static_cast<float>(v[2 * i]), static_cast<float>(v[2 * i + 1]));
    }
    if (mode == 4) {
      std::vector<double> idx;
      if (prim.contains("indices")) {
        idx = ReadAccessor(f, prim["indices"].get<std::size_t>(), &comps, name);
        if (comps != 1) throw InputError(name, "indices must be SCALAR");
      } else {
        for (std::size_t i = 0; i < n; ++i) idx.push_back(static_cast<double>(i));
      }
      if (idx.size() % 3) throw InputError(name, "index count is not a multiple of 3");
      for (double v : idx) {  // before the cast: a float accessor may hold any value
        if (!(v >= 0 && v < 4294967296.0)) throw InputError(name, fmt::format("vertex index {} out of range", v));
      }
      for (std::size_t i = 0; i < idx.size(); i += 3) {
        m.triangles.push_back({static_cast<std::uint32_t>(idx[i]), static_cast<std::uint32_t>(idx[i + 1]), static_cast<std::uint32_t>(idx[i + 2])});
      }
    }
  }
  m.Check(name);
  // The base-colour image: embedded (bufferView) or a file beside the .glb.
  if (prim.contains("material") && f.j.contains("materials")) {
    const auto& mat = f.j["materials"].at(prim["material"].get<std::size_t>());
    if (mat.contains("pbrMetallicRoughness") && mat["pbrMetallicRoughness"].contains("baseColorTexture")) {
      const auto& info = mat["pbrMetallicRoughness"]["baseColorTexture"];
      if (info.value("texCoord", 0) != 0) throw InputError(name, "only textures on TEXCOORD_0 are read");
      const auto& image = f.j.at("images").at(f.j.at("textures").at(info.at("index").get<std::size_t>()).at("source").get<std::size_t>());
      if (image.contains("bufferView")) {
        const std::string_view bytes = ViewBytes(f, image["bufferView"].get<std::size_t>(), name);
        const cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
        out.atlas = cv::imdecode(raw, cv::IMREAD_COLOR);
        if (out.atlas.empty()) throw InputError(name, "the embedded texture image does not decode");
      } else {
        const std::string uri = image.at("uri").get<std::string>();
        if (uri.rfind("data:", 0) == 0) throw InputError(name, "data: URI images are not read");
        out.atlas = cv::imread((base_dir / uri).string(), cv::IMREAD_COLOR);
        if (out.atlas.empty()) throw InputError((base_dir / uri).string(), "texture image missing or unreadable");
      }
    }
  }
  if (!out.uvs.empty() && out.uvs.size() != m.vertices.size()) throw InputError(name, "TEXCOORD_0 count differs from POSITION");
  return out;
}

}  // namespace

TexturedMesh ReadGlbMesh(const fs::path& path) { return ParseGlbMesh(ReadFile(path), path.string(), path.parent_path()); }

TexturedMesh ParseGlbMesh(std::string_view data, const std::string& name, const fs::path& base_dir) {
  try {
    return ParseGlbImpl(data, name, base_dir);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(name, fmt::format("malformed glTF JSON: {}", e.what()));
  }
}

void GlbOptions::Check() const {
  ProblemList problems("glTF options");
  problems.Require(position_bits >= 1 && position_bits <= 30, "position_bits must be in [1, 30]");
  problems.Require(normal_bits >= 1 && normal_bits <= 30, "normal_bits must be in [1, 30]");
  problems.Require(compression_level >= 0 && compression_level <= 10, "compression_level must be in [0, 10]");
  problems.Require(texcoord_bits >= 1 && texcoord_bits <= 30, "texcoord_bits must be in [1, 30]");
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

void WriteGlb(const fs::path& path, const TexturedMesh& mesh, const GlbOptions& options) {
  options.Check();
  mesh.Check(path.string());
  GlbTexture tex;
  tex.uvs = &mesh.uvs;
  tex.png = EncodeAtlasPng(mesh.atlas);
  if (options.draco) {
    WriteDracoGlb(path, mesh.mesh, options, &tex);
  } else {
    WriteGlbImpl(path, mesh.mesh.vertices, mesh.mesh.normals, {}, &mesh.mesh.triangles, &tex);
  }
}

}  // namespace vitrine::cloud
