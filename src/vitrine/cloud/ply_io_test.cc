#include "vitrine/cloud/ply_io.h"

#include <gtest/gtest.h>

#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/PointCloudIO.h>
#include <open3d/io/TriangleMeshIO.h>
#include <random>

#include "vitrine/cloud/cloud_test_util.h"
#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

using test::ExpectSameCloud;
using test::RandomCloud;

TEST(Ply, RoundTripBinaryAndAscii) {
  testing::TempDir dir;
  for (bool binary : {true, false}) {
    for (int attrs = 0; attrs < 4; ++attrs) {
      const PointCloud cloud = RandomCloud(1000 + attrs, attrs & 1, attrs & 2, attrs);
      const auto path = dir / fmt::format("c{}{}.ply", binary, attrs);
      WritePly(path, cloud, binary);
      ExpectSameCloud(cloud, ReadPly(path));
    }
  }
  // Empty clouds are valid files.
  WritePly(dir / "empty.ply", PointCloud{});
  EXPECT_TRUE(ReadPly(dir / "empty.ply").empty());
}

TEST(Ply, Open3DReadsOurFiles) {
  testing::TempDir dir;
  // More than one streamed chunk (65536 vertices).
  const PointCloud cloud = RandomCloud(70000, true, true, 42);
  for (bool binary : {true, false}) {
    const auto path = dir / (binary ? "b.ply" : "a.ply");
    WritePly(path, cloud, binary);
    open3d::geometry::PointCloud o3d;
    ASSERT_TRUE(open3d::io::ReadPointCloud(path.string(), o3d));
    ASSERT_EQ(o3d.points_.size(), cloud.size());
    ASSERT_EQ(o3d.colors_.size(), cloud.size());
    ASSERT_EQ(o3d.normals_.size(), cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      ASSERT_EQ(o3d.points_[i].cast<float>(), cloud.points[i]) << i;
      ASSERT_EQ(o3d.normals_[i].cast<float>(), cloud.normals[i]) << i;
      ASSERT_NEAR(o3d.colors_[i].x() * 255.0, cloud.colors[i].r, 1e-6);
      ASSERT_NEAR(o3d.colors_[i].y() * 255.0, cloud.colors[i].g, 1e-6);
      ASSERT_NEAR(o3d.colors_[i].z() * 255.0, cloud.colors[i].b, 1e-6);
    }
  }
}

TEST(Ply, MeshRoundTripAndOpen3D) {
  testing::TempDir dir;
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  mesh.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {9, 9, 9}};
  mesh.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  mesh.ComputeVertexNormals();
  for (bool binary : {true, false}) {
    const auto path = dir / (binary ? "m.ply" : "ma.ply");
    WritePly(path, mesh, binary);
    const TriangleMesh back = ReadPlyMesh(path);
    EXPECT_EQ(back.vertices, mesh.vertices);
    EXPECT_EQ(back.colors, mesh.colors);
    EXPECT_EQ(back.triangles, mesh.triangles);
    open3d::geometry::TriangleMesh o3d;
    ASSERT_TRUE(open3d::io::ReadTriangleMesh(path.string(), o3d));
    ASSERT_EQ(o3d.triangles_.size(), 4u);
    EXPECT_EQ(o3d.triangles_[3], Eigen::Vector3i(1, 2, 3));
    EXPECT_EQ(o3d.vertices_.size(), 4u);
  }
  mesh.triangles.push_back({0, 1, 7});
  EXPECT_THROW(WritePly(dir / "bad.ply", mesh), InputError);
  EXPECT_FALSE(fs::exists(dir / "bad.ply"));
}

TEST(Ply, ReadsForeignLayouts) {
  // Big-endian doubles, float colours, an extra element and a quad face.
  std::string s =
      "ply\r\nformat binary_big_endian 1.0\r\ncomment x\r\nelement vertex 4\r\nproperty double x\r\n"
      "property double y\r\nproperty double z\r\nproperty float red\r\nproperty float green\r\nproperty float blue\r\n"
      "property list uchar int junk\r\nelement face 1\r\nproperty list uchar uint vertex_index\r\n"
      "element extra 1\r\nproperty short q\r\nend_header\r\n";
  auto put = [&](auto v) {
    char b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    std::reverse(b, b + sizeof(v));
    s.append(b, sizeof(v));
  };
  for (int i = 0; i < 4; ++i) {
    put(double(i));
    put(double(2 * i));
    put(double(-i));
    put(1.0f);
    put(0.5f);
    put(0.0f);
    put(std::uint8_t(1));
    put(std::int32_t(5));
  }
  put(std::uint8_t(4));
  for (std::uint32_t v : {0u, 1u, 2u, 3u}) put(v);
  put(std::int16_t(3));
  const TriangleMesh mesh = ParsePly(s, "foreign.ply");
  ASSERT_EQ(mesh.vertices.size(), 4u);
  EXPECT_EQ(mesh.vertices[3], Eigen::Vector3f(3, 6, -3));
  EXPECT_EQ(mesh.colors[2], (Rgb{255, 128, 0}));
  ASSERT_EQ(mesh.triangles.size(), 2u);
  EXPECT_EQ(mesh.triangles[1], (std::array<std::uint32_t, 3>{0, 2, 3}));
}

TEST(Ply, CorruptFilesThrowInputErrorNamingTheFile) {
  const std::vector<std::string> bad = {
      "",
      "plx\n",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",  // no end_header
      "ply\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty floot x\nend_header\n1\n",
      "ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\n"
      "property float z\nend_header\nabc",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 5\n",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "nan 0 0\n",
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "1 zz 0\n",
  };
  for (const auto& s : bad) {
    try {
      ParsePly(s, "broken.ply");
      ADD_FAILURE() << "accepted: " << s;
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("broken.ply", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW(ReadPly("/nonexistent/x.ply"), InputError);
}

TEST(Ply, FuzzedFilesNeverCrash) {
  testing::TempDir dir;
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.colors = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9}};
  mesh.triangles = {{0, 1, 2}};
  std::mt19937 rng(7);
  for (bool binary : {true, false}) {
    WritePly(dir / "f.ply", mesh, binary);
    const std::string good = ReadFile(dir / "f.ply");
    for (int iter = 0; iter < 3000; ++iter) {
      std::string s = good;
      const int edits = 1 + rng() % 4;
      for (int e = 0; e < edits; ++e) {
        const std::size_t at = rng() % s.size();
        switch (rng() % 3) {
          case 0: s[at] = static_cast<char>(rng()); break;
          case 1: s.erase(at, 1 + rng() % 8); break;
          default: s.resize(at); break;
        }
        if (s.empty()) break;
      }
      try {
        const TriangleMesh m = ParsePly(s, "fuzz.ply");
        m.Check("fuzz.ply");  // whatever was accepted is self-consistent
      } catch (const InputError&) {
      }
    }
  }
}


TEST(Ply, DataBeyondTheDeclaredElementsIsRefused) {
  const std::string header = "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  // ASCII: a second vertex line the header does not count; white space after the data is fine.
  EXPECT_NO_THROW(ParsePly("ply\nformat ascii 1.0\n" + header + "1 2 3\n\n  \n", "ok.ply"));
  try {
    ParsePly("ply\nformat ascii 1.0\n" + header + "1 2 3\n4 5 6\n", "extra.ply");
    ADD_FAILURE() << "an undeclared vertex was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("extra.ply", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("1 vertex"), std::string::npos) << e.what();
  }
  // Binary: 12 bytes of one float vertex, then a second vertex; a final line break is tolerated.
  std::string one(12, '\0'), body = "ply\nformat binary_little_endian 1.0\n" + header + one;
  EXPECT_NO_THROW(ParsePly(body, "ok.ply"));
  EXPECT_NO_THROW(ParsePly(body + "\n", "ok.ply"));
  EXPECT_THROW(ParsePly(body + one, "extra.ply"), InputError);
}

}  // namespace
}  // namespace vitrine::cloud
