#include "vitrine/cloud/gltf_io.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cmath>
#include <cstring>
#include <set>
#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>
#include <nlohmann/json.hpp>

#include "vitrine/cloud/gltf_validator_test_util.h"
#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

TriangleMesh Tetrahedron() {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1.5f}};
  mesh.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {9, 9, 9}};
  mesh.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  mesh.ComputeVertexNormals();
  return mesh;
}

std::uint32_t U32(const std::string& s, std::size_t at) {
  std::uint32_t v;
  std::memcpy(&v, s.data() + at, 4);
  return v;
}

// Parses the GLB container and returns its JSON chunk, checking the layout rules.
nlohmann::json ParseGlb(const fs::path& path, std::size_t* bin_size) {
  const std::string s = ReadFile(path);
  EXPECT_EQ(U32(s, 0), 0x46546C67u);
  EXPECT_EQ(U32(s, 4), 2u);
  EXPECT_EQ(U32(s, 8), s.size());
  const std::uint32_t json_len = U32(s, 12);
  EXPECT_EQ(json_len % 4, 0u);
  EXPECT_EQ(U32(s, 16), 0x4E4F534Au);
  const std::size_t bin_at = 20 + json_len;
  *bin_size = U32(s, bin_at);
  EXPECT_EQ(U32(s, bin_at + 4), 0x004E4942u);
  EXPECT_EQ(bin_at + 8 + *bin_size, s.size());
  return nlohmann::json::parse(s.substr(20, json_len));
}

using testing_util::ValidatorErrors;

TEST(Glb, MeshLayoutAccessorsAndBounds) {
  testing::TempDir dir;
  const TriangleMesh mesh = Tetrahedron();
  WriteGlb(dir / "t.glb", mesh);
  std::size_t bin = 0;
  const auto j = ParseGlb(dir / "t.glb", &bin);
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_EQ(j["buffers"][0]["byteLength"].get<std::size_t>(), bin);
  EXPECT_EQ(bin, 4u * 12 + 4u * 12 + 4u * 4 + 4u * 12);
  const auto& prim = j["meshes"][0]["primitives"][0];
  EXPECT_EQ(prim["mode"], 4);
  const auto& pos = j["accessors"][prim["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(pos["count"], 4);
  EXPECT_EQ(pos["min"], nlohmann::json({0.0, 0.0, 0.0}));
  EXPECT_EQ(pos["max"], nlohmann::json({1.0, 1.0, 1.5}));
  const auto& idx = j["accessors"][prim["indices"].get<int>()];
  EXPECT_EQ(idx["count"], 12);
  EXPECT_EQ(idx["componentType"], 5125);
  for (const auto& v : j["bufferViews"]) EXPECT_EQ(v["byteOffset"].get<int>() % 4, 0);
  EXPECT_THROW(WriteGlb(dir / "e.glb", TriangleMesh{}), InputError);
  EXPECT_FALSE(fs::exists(dir / "e.glb"));
}

TEST(Glb, KhronosValidatorReportsNoErrors) {
  testing::TempDir dir;
  TriangleMesh mesh = Tetrahedron();
  WriteGlb(dir / "mesh.glb", mesh);
  mesh.normals.clear();
  mesh.colors.clear();
  WriteGlb(dir / "bare.glb", mesh);
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 2, 3}, {-1, 0.5f, 2}};
  cloud.colors = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9}};
  WriteGlb(dir / "cloud.glb", cloud);
  for (const char* name : {"mesh.glb", "bare.glb", "cloud.glb"}) {
    std::string report;
    const int errors = ValidatorErrors(dir / name, &report);
    if (errors < 0) GTEST_SKIP() << "node or tools/gltf-validator not installed (run scripts/setup)";
    EXPECT_EQ(errors, 0) << name << ":\n" << report;
  }
}

// A wavy coloured height field: a manifold mesh with a boundary, shared vertices and normals.
TriangleMesh HeightField(int nx, int ny) {
  TriangleMesh m;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      m.vertices.emplace_back(i * 0.02f, j * 0.02f, 0.05f * std::sin(i * 0.3f) * std::cos(j * 0.2f));
      m.colors.push_back({static_cast<std::uint8_t>(i * 5), static_cast<std::uint8_t>(j * 6), 77});
    }
  }
  for (int j = 0; j + 1 < ny; ++j) {
    for (int i = 0; i + 1 < nx; ++i) {
      const std::uint32_t a = j * nx + i, b = a + 1, c = a + nx, d = c + 1;
      m.triangles.push_back({a, b, d});
      m.triangles.push_back({a, d, c});
    }
  }
  m.ComputeVertexNormals();
  return m;
}

TEST(Glb, DracoCompressedMeshValidatesAndDecodesWithinQuantisation) {
  testing::TempDir dir;
  const TriangleMesh mesh = HeightField(50, 40);
  GlbOptions o;
  o.draco = true;
  WriteGlb(dir / "d.glb", mesh, o);
  WriteGlb(dir / "plain.glb", mesh);
  EXPECT_LT(fs::file_size(dir / "d.glb") * 3, fs::file_size(dir / "plain.glb"));

  std::size_t bin = 0;
  const auto j = ParseGlb(dir / "d.glb", &bin);
  EXPECT_EQ(j["extensionsRequired"], nlohmann::json({"KHR_draco_mesh_compression"}));
  const auto& prim = j["meshes"][0]["primitives"][0];
  const auto& ext = prim["extensions"]["KHR_draco_mesh_compression"];
  for (const auto& a : j["accessors"]) EXPECT_FALSE(a.contains("bufferView"));
  const auto& view = j["bufferViews"][ext["bufferView"].get<int>()];
  const std::string file = ReadFile(dir / "d.glb");
  const std::size_t bin_at = 20 + U32(file, 12) + 8;
  const std::string stream = file.substr(bin_at + view["byteOffset"].get<std::size_t>(), view["byteLength"].get<std::size_t>());

  // Decode with Draco's own decoder.
  draco::DecoderBuffer in;
  in.Init(stream.data(), stream.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  ASSERT_TRUE(decoded.ok()) << decoded.status().error_msg_string();
  const std::unique_ptr<draco::Mesh> back = std::move(decoded).value();
  ASSERT_EQ(back->num_points(), mesh.vertices.size());
  ASSERT_EQ(back->num_faces(), mesh.triangles.size());
  EXPECT_EQ(j["accessors"][prim["attributes"]["POSITION"].get<int>()]["count"].get<std::size_t>(), mesh.vertices.size());
  EXPECT_EQ(j["accessors"][prim["indices"].get<int>()]["count"].get<std::size_t>(), mesh.triangles.size() * 3);
  const auto* pos = back->GetAttributeByUniqueId(ext["attributes"]["POSITION"].get<std::uint32_t>());
  const auto* col = back->GetAttributeByUniqueId(ext["attributes"]["COLOR_0"].get<std::uint32_t>());
  const auto* nrm = back->GetAttributeByUniqueId(ext["attributes"]["NORMAL"].get<std::uint32_t>());
  ASSERT_TRUE(pos && col && nrm);
  EXPECT_EQ(pos->attribute_type(), draco::GeometryAttribute::POSITION);
  EXPECT_EQ(col->attribute_type(), draco::GeometryAttribute::COLOR);

  // Edgebreaker renumbers the vertices: match each decoded one to its nearest original.
  const double tol = DracoPositionTolerance(mesh, o.position_bits);
  EXPECT_GT(tol, 0.0);
  std::vector<std::uint32_t> original(back->num_points());
  std::vector<bool> used(mesh.vertices.size());
  for (draco::PointIndex p(0); p < back->num_points(); ++p) {
    float v[3], n[3];
    std::uint8_t c[3];
    pos->GetMappedValue(p, v);
    col->GetMappedValue(p, c);
    nrm->GetMappedValue(p, n);
    const Eigen::Vector3f q(v[0], v[1], v[2]);
    std::size_t best = 0;
    for (std::size_t k = 1; k < mesh.vertices.size(); ++k) {
      if ((mesh.vertices[k] - q).squaredNorm() < (mesh.vertices[best] - q).squaredNorm()) best = k;
    }
    ASSERT_LE((mesh.vertices[best] - q).cwiseAbs().maxCoeff(), tol * 1.001 + 1e-7) << p.value();
    ASSERT_FALSE(used[best]) << "two decoded vertices match original " << best;
    used[best] = true;
    original[p.value()] = static_cast<std::uint32_t>(best);
    EXPECT_EQ((Rgb{c[0], c[1], c[2]}), mesh.colors[best]);
    EXPECT_GT(Eigen::Vector3f(n[0], n[1], n[2]).dot(mesh.normals[best]), 0.999f);
  }
  // The decoded triangles are the original ones (same vertices, same winding up to rotation).
  std::set<std::array<std::uint32_t, 3>> triangles;
  auto canonical = [](std::array<std::uint32_t, 3> t) {
    while (t[0] != std::min({t[0], t[1], t[2]})) t = {t[1], t[2], t[0]};
    return t;
  };
  for (const auto& t : mesh.triangles) triangles.insert(canonical(t));
  for (draco::FaceIndex f(0); f < back->num_faces(); ++f) {
    const auto& face = back->face(f);
    const std::array<std::uint32_t, 3> t = {original[face[0].value()], original[face[1].value()], original[face[2].value()]};
    ASSERT_TRUE(triangles.count(canonical(t))) << f.value();
  }

  std::string report;
  const int errors = ValidatorErrors(dir / "d.glb", &report);
  if (errors < 0) GTEST_SKIP() << "node or tools/gltf-validator not installed (run scripts/setup)";
  EXPECT_EQ(errors, 0) << report;
  EXPECT_THROW(WriteGlb(dir / "e.glb", TriangleMesh{}, o), InputError);
  o.position_bits = 0;
  EXPECT_THROW(WriteGlb(dir / "e.glb", mesh, o), OptionsError);
}

}  // namespace
}  // namespace vitrine::cloud
