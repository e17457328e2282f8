#include "vitrine/cloud/gltf_io.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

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

// Runs the Khronos validator (tools/gltf-validator, installed by scripts/setup).
// Returns the number of errors, or -1 when node or the validator is not installed.
int ValidatorErrors(const fs::path& glb, std::string* report) {
  const fs::path tool = fs::path(VITRINE_SOURCE_DIR) / "tools/gltf-validator";
  if (!fs::exists(tool / "node_modules/gltf-validator") || std::system("node --version > /dev/null 2>&1") != 0) {
    return -1;
  }
  const std::string cmd = "node '" + (tool / "validate.js").string() + "' '" + glb.string() + "'";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof(buf), pipe)) > 0) report->append(buf, n);
  pclose(pipe);
  const auto j = nlohmann::json::parse(*report);
  return j["issues"]["numErrors"].get<int>();
}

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

}  // namespace
}  // namespace vitrine::cloud
