// Textured mesh export: .glb (Khronos validator, read back, Draco), .obj (+ .mtl + png, read by
// Open3D) and .ply (MeshLab's texcoord convention, read back by our reader and by Open3D).
#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>

#include "vitrine/cloud/cloud_io.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/gltf_validator_test_util.h"
#include "vitrine/cloud/obj_io.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/cloud/texture_test_util.h"
#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

using testing_util::ValidatorErrors;

const TexturedMesh& BoxAtlas() {
  static const TexturedMesh tm = [] {
    const TriangleMesh mesh = test::BoxScene();
    return BuildTextureAtlas(mesh, test::BoxViews(mesh, true));
  }();
  return tm;
}

std::uint32_t U32(const std::string& s, std::size_t at) {
  std::uint32_t v;
  std::memcpy(&v, s.data() + at, 4);
  return v;
}

nlohmann::json GlbJson(const fs::path& path) {
  const std::string s = ReadFile(path);
  EXPECT_EQ(U32(s, 8), s.size());
  const std::uint32_t json_len = U32(s, 12);
  EXPECT_EQ(json_len % 4, 0u);
  const std::size_t bin_at = 20 + json_len;
  EXPECT_EQ(U32(s, bin_at + 4), 0x004E4942u);
  EXPECT_EQ(bin_at + 8 + U32(s, bin_at), s.size());
  return nlohmann::json::parse(s.substr(20, json_len));
}

TEST(TexturedGlb, HasTexcoordsAndAnEmbeddedPngValidatesAndReadsBack) {
  testing::TempDir dir;
  const TexturedMesh& tm = BoxAtlas();
  WriteGlb(dir / "t.glb", tm);
  const auto j = GlbJson(dir / "t.glb");
  const auto& prim = j["meshes"][0]["primitives"][0];
  ASSERT_TRUE(prim["attributes"].contains("TEXCOORD_0"));
  EXPECT_FALSE(prim["attributes"].contains("COLOR_0"));  // would multiply into the texture
  const auto& uv = j["accessors"][prim["attributes"]["TEXCOORD_0"].get<int>()];
  EXPECT_EQ(uv["type"], "VEC2");
  EXPECT_EQ(uv["count"].get<std::size_t>(), tm.mesh.vertices.size());
  EXPECT_EQ(j["images"][0]["mimeType"], "image/png");
  const auto& image_view = j["bufferViews"][j["images"][0]["bufferView"].get<int>()];
  EXPECT_FALSE(image_view.contains("target"));
  for (const auto& v : j["bufferViews"]) EXPECT_EQ(v["byteOffset"].get<std::size_t>() % 4, 0u);
  EXPECT_EQ(j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"], 0);
  EXPECT_EQ(j["materials"][0]["pbrMetallicRoughness"]["metallicFactor"], 0.0);
  EXPECT_EQ(prim["material"], 0);

  const TexturedMesh back = ReadGlbMesh(dir / "t.glb");
  EXPECT_EQ(back.mesh.vertices, tm.mesh.vertices);
  EXPECT_EQ(back.mesh.triangles, tm.mesh.triangles);
  EXPECT_EQ(back.uvs, tm.uvs);
  ASSERT_EQ(back.atlas.size(), tm.atlas.size());
  EXPECT_EQ(cv::norm(back.atlas, tm.atlas, cv::NORM_INF), 0.0);  // PNG is lossless
  EXPECT_TRUE(back.mesh.colors.empty());

  std::string report;
  const int errors = ValidatorErrors(dir / "t.glb", &report);
  if (errors < 0) GTEST_SKIP() << "node or tools/gltf-validator not installed (run scripts/setup)";
  EXPECT_EQ(errors, 0) << report;
}

TEST(TexturedGlb, DracoKeepsTheTexcoordsWithinTheirQuantisation) {
  testing::TempDir dir;
  const TexturedMesh& tm = BoxAtlas();
  GlbOptions o;
  o.draco = true;
  WriteGlb(dir / "d.glb", tm, o);
  const auto j = GlbJson(dir / "d.glb");
  const auto& prim = j["meshes"][0]["primitives"][0];
  EXPECT_TRUE(prim["extensions"]["KHR_draco_mesh_compression"]["attributes"].contains("TEXCOORD_0"));
  EXPECT_EQ(j["images"][0]["bufferView"], 1);
  const TexturedMesh back = ReadGlbMesh(dir / "d.glb");
  ASSERT_EQ(back.mesh.triangles.size(), tm.mesh.triangles.size());
  ASSERT_EQ(back.uvs.size(), back.mesh.vertices.size());
  EXPECT_EQ(cv::norm(back.atlas, tm.atlas, cv::NORM_INF), 0.0);
  // Edgebreaker renumbers: every decoded vertex matches an original one in position and UV.
  const double pos_tol = DracoPositionTolerance(tm.mesh, o.position_bits) * 1.001 + 1e-7;
  const double uv_tol = 1.0 / ((1u << o.texcoord_bits) - 1) + 1e-7;  // UV range <= 1, half a step each way
  for (std::size_t i = 0; i < back.mesh.vertices.size(); ++i) {
    bool found = false;
    for (std::size_t k = 0; k < tm.mesh.vertices.size() && !found; ++k) {
      found = (tm.mesh.vertices[k] - back.mesh.vertices[i]).cwiseAbs().maxCoeff() <= pos_tol &&
              (tm.uvs[k] - back.uvs[i]).cwiseAbs().maxCoeff() <= uv_tol;
    }
    ASSERT_TRUE(found) << "decoded vertex " << i;
  }
  std::string report;
  const int errors = ValidatorErrors(dir / "d.glb", &report);
  if (errors < 0) GTEST_SKIP() << "node or tools/gltf-validator not installed (run scripts/setup)";
  EXPECT_EQ(errors, 0) << report;
}

TEST(TexturedObj, Open3DReadsTheMeshUvsAndTexture) {
  testing::TempDir dir;
  const TexturedMesh& tm = BoxAtlas();
  WriteObj(dir / "box.obj", tm);
  EXPECT_TRUE(fs::exists(dir / "box.mtl"));
  EXPECT_TRUE(fs::exists(dir / "box_texture.png"));
  std::vector<std::uint32_t> first;
  tm.MergedVertexIndex(&first);
  open3d::geometry::TriangleMesh o3d;
  ASSERT_TRUE(open3d::io::ReadTriangleMesh((dir / "box.obj").string(), o3d));
  // The OBJ holds each position once (f v/vt/vn); Open3D's reader (Assimp) splits them again per
  // distinct v/vt/vn, which gives exactly our split vertices.
  ASSERT_EQ(o3d.vertices_.size(), tm.mesh.vertices.size());
  ASSERT_EQ(o3d.triangles_.size(), tm.mesh.triangles.size());
  const std::string obj = ReadFile(dir / "box.obj");
  std::size_t v_lines = 0;
  for (std::size_t at = 0; (at = obj.find("\nv ", at)) != std::string::npos; ++at) ++v_lines;
  EXPECT_EQ(v_lines, first.size());
  ASSERT_EQ(o3d.triangle_uvs_.size(), 3 * tm.mesh.triangles.size());
  // Assimp adds a default material: the triangles use ours, whose texture is the atlas.
  ASSERT_EQ(o3d.triangle_material_ids_.size(), tm.mesh.triangles.size());
  const int material = o3d.triangle_material_ids_[0];
  for (int id : o3d.triangle_material_ids_) ASSERT_EQ(id, material);
  ASSERT_LT(static_cast<std::size_t>(material), o3d.textures_.size());
  EXPECT_EQ(o3d.textures_[material].width_, tm.atlas.cols);
  EXPECT_EQ(o3d.textures_[material].height_, tm.atlas.rows);
  for (std::size_t t = 0; t < tm.mesh.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = tm.mesh.triangles[t][k];
      ASSERT_EQ(o3d.vertices_[o3d.triangles_[t][k]].cast<float>(), tm.mesh.vertices[v]);
      const Eigen::Vector2d& uv = o3d.triangle_uvs_[3 * t + k];
      ASSERT_NEAR(uv.x(), tm.uvs[v].x(), 1e-6);
      ASSERT_NEAR(uv.y(), 1.0 - tm.uvs[v].y(), 1e-6);  // OBJ's v points up
    }
  }
}

TEST(TexturedPly, MeshLabConventionReadsBackAndOpen3DReadsTheGeometry) {
  testing::TempDir dir;
  const TexturedMesh& tm = BoxAtlas();
  for (bool binary : {true, false}) {
    const fs::path path = dir / (binary ? "b.ply" : "a.ply");
    WritePly(path, tm, binary);
    const std::string content = ReadFile(path);
    const std::string header = content.substr(0, content.find("end_header"));
    EXPECT_NE(header.find(fmt::format("comment TextureFile {}\n", AtlasImagePath(path).filename().string())), std::string::npos);
    EXPECT_NE(header.find("property list uchar float texcoord\n"), std::string::npos);
    const TexturedMesh back = ReadPlyTexturedMesh(path);
    ASSERT_TRUE(back.HasTexture());
    ASSERT_EQ(back.mesh.triangles.size(), tm.mesh.triangles.size());
    EXPECT_EQ(back.mesh.vertices.size(), tm.mesh.vertices.size());  // split again per UV
    EXPECT_EQ(cv::norm(back.atlas, tm.atlas, cv::NORM_INF), 0.0);
    for (std::size_t t = 0; t < tm.mesh.triangles.size(); ++t) {
      for (int k = 0; k < 3; ++k) {
        const std::uint32_t a = tm.mesh.triangles[t][k], b = back.mesh.triangles[t][k];
        ASSERT_EQ(back.mesh.vertices[b], tm.mesh.vertices[a]);
        ASSERT_NEAR(back.uvs[b].x(), tm.uvs[a].x(), 1e-6);
        ASSERT_NEAR(back.uvs[b].y(), tm.uvs[a].y(), 1e-6);
        ASSERT_EQ(back.mesh.colors[b], tm.mesh.colors[a]);
      }
    }
    // Open3D's PLY reader skips the texcoords but reads the geometry.
    std::vector<std::uint32_t> first;
    tm.MergedVertexIndex(&first);
    open3d::geometry::TriangleMesh o3d;
    ASSERT_TRUE(open3d::io::ReadTriangleMesh(path.string(), o3d));
    EXPECT_EQ(o3d.vertices_.size(), first.size());
    EXPECT_EQ(o3d.triangles_.size(), tm.mesh.triangles.size());
  }
  // A plain PLY reads as an untextured mesh.
  WritePly(dir / "plain.ply", tm.mesh);
  EXPECT_FALSE(ReadPlyTexturedMesh(dir / "plain.ply").HasTexture());
}

TEST(TexturedMeshFile, ChoosesTheFormatByExtension) {
  testing::TempDir dir;
  const TexturedMesh& tm = BoxAtlas();
  for (const char* name : {"m.glb", "m.OBJ", "m.ply"}) WriteTexturedMeshFile(dir / name, tm);
  EXPECT_TRUE(fs::exists(dir / "m_texture.png"));
  EXPECT_TRUE(ReadTexturedMeshFile(dir / "m.glb").HasTexture());
  EXPECT_TRUE(ReadTexturedMeshFile(dir / "m.ply").HasTexture());
  MeshFileOptions o;
  o.glb.draco = true;
  EXPECT_THROW(WriteTexturedMeshFile(dir / "x.obj", tm, o), OptionsError);
  EXPECT_THROW(WriteTexturedMeshFile(dir / "x.stl", tm), OptionsError);
  TexturedMesh broken = tm;
  broken.uvs.pop_back();
  EXPECT_THROW(WriteTexturedMeshFile(dir / "x.glb", broken), InputError);
  EXPECT_FALSE(fs::exists(dir / "x.glb"));
  EXPECT_THROW(ReadGlbMesh(dir / "m.ply"), InputError);
}

}  // namespace
}  // namespace vitrine::cloud
