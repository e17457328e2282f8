#include "vitrine/cloud/poisson.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "vitrine/cloud/cloud_io.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/gltf_validator_test_util.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

const Eigen::Vector3f kCentre(0.3f, -0.2f, 0.5f);
constexpr float kRadius = 1.0f;

// Fibonacci sphere: n nearly uniform samples; red above the equator, blue below.
PointCloud SphereCloud(int n, bool normals) {
  PointCloud c;
  const double golden = M_PI * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z), a = golden * i;
    const Eigen::Vector3f u(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)), static_cast<float>(z));
    c.points.push_back(kCentre + kRadius * u);
    if (normals) c.normals.push_back(u);
    c.colors.push_back(z > 0 ? Rgb{255, 0, 0} : Rgb{0, 0, 255});
  }
  return c;
}

const Eigen::Vector3f kHalf(0.5f, 0.3f, 0.2f);

// Uniform random samples (by area) of the surface of a box of half-sizes kHalf around kCentre.
PointCloud BoxCloud(int n) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  const float areas[3] = {kHalf.y() * kHalf.z(), kHalf.x() * kHalf.z(), kHalf.x() * kHalf.y()};  // faces normal to x, y, z
  std::discrete_distribution<int> axis({areas[0], areas[1], areas[2]});
  PointCloud c;
  for (int i = 0; i < n; ++i) {
    const int k = axis(rng);
    Eigen::Vector3f p(u(rng), u(rng), u(rng));
    p[k] = u(rng) < 0 ? -1.0f : 1.0f;
    // 0.2 mm of jitter: exactly coplanar faces make the Delaunay graph behind Open3D's normal
    // orientation (qhull) degenerate and ~25x slower; scans are never exactly flat anyway.
    const Eigen::Vector3f jitter(u(rng), u(rng), u(rng));
    c.points.push_back(kCentre + p.cwiseProduct(kHalf) + 0.0002f * jitter);
    c.colors.push_back({static_cast<std::uint8_t>(80 * k), 128, 128});
  }
  return c;
}

float SphereDistance(const Eigen::Vector3f& v) { return std::abs((v - kCentre).norm() - kRadius); }

// Unsigned distance to the box surface (inside points: to the nearest face).
float BoxDistance(const Eigen::Vector3f& v) {
  const Eigen::Vector3f q = (v - kCentre).cwiseAbs() - kHalf;
  const float outside = q.cwiseMax(0.0f).norm();
  const float inside = std::min(q.maxCoeff(), 0.0f);
  return std::abs(outside + inside);
}

// Share of the vertex normals pointing away from the centre.
double OutwardShare(const TriangleMesh& m) {
  int out = 0;
  for (std::size_t i = 0; i < m.vertices.size(); ++i) out += m.normals[i].dot(m.vertices[i] - kCentre) > 0;
  return static_cast<double>(out) / m.vertices.size();
}

// Depth 7 (cells of 1.7 % of the diameter) keeps the tests fast on two cores; the sphere still
// comes out within 0.1 % of its radius.
TEST(Poisson, SphereWithNormalsLiesOnTheSurfaceAndKeepsColours) {
  PoissonOptions o;
  o.depth = 7;
  PoissonStats stats;
  const TriangleMesh mesh = PoissonReconstruct(SphereCloud(8000, true), o, &stats);
  EXPECT_FALSE(stats.estimated_normals);
  ASSERT_GT(mesh.triangles.size(), 5000u);
  ASSERT_EQ(mesh.colors.size(), mesh.vertices.size());
  // 2 % of the vertices (the lowest densities) go.
  EXPECT_NEAR(static_cast<double>(stats.removed_vertices) / stats.poisson_vertices, 0.02, 0.005);
  float worst = 0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, SphereDistance(v));
  EXPECT_LT(worst, 0.005f * kRadius);
  EXPECT_GT(OutwardShare(mesh), 0.999);  // triangles wind counter-clockwise seen from outside
  // Colours: interpolated from the samples, so pure away from the equator.
  int checked = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const float dz = mesh.vertices[i].z() - kCentre.z();
    if (std::abs(dz) < 0.2f) continue;
    ++checked;
    if (dz > 0) {
      ASSERT_GT(mesh.colors[i].r, 240) << i;
      ASSERT_LT(mesh.colors[i].b, 15) << i;
    } else {
      ASSERT_GT(mesh.colors[i].b, 240) << i;
      ASSERT_LT(mesh.colors[i].r, 15) << i;
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(Poisson, SphereWithoutNormalsEstimatesAndOrientsThem) {
  PoissonOptions o;
  o.depth = 7;
  PoissonStats stats;
  const TriangleMesh mesh = PoissonReconstruct(SphereCloud(8000, false), o, &stats);
  EXPECT_TRUE(stats.estimated_normals);
  EXPECT_GT(stats.normal_radius, 0.0);
  ASSERT_GT(mesh.triangles.size(), 5000u);
  float worst = 0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, SphereDistance(v));
  EXPECT_LT(worst, 0.005f * kRadius);
  EXPECT_GT(OutwardShare(mesh), 0.999);
}

TEST(Poisson, BoxWithoutNormals) {
  PoissonOptions o;
  o.depth = 7;
  const TriangleMesh mesh = PoissonReconstruct(BoxCloud(15000), o);
  ASSERT_GT(mesh.triangles.size(), 5000u);
  // Poisson rounds the edges and corners a little: allow 2 % of the largest half-size there;
  // away from the edges the faces are much flatter than that.
  float worst = 0, worst_face = 0;
  for (const auto& v : mesh.vertices) {
    const float d = BoxDistance(v);
    worst = std::max(worst, d);
    const Eigen::Vector3f q = ((v - kCentre).cwiseAbs() - kHalf).cwiseAbs();
    std::array<float, 3> s = {q.x(), q.y(), q.z()};
    std::sort(s.begin(), s.end());
    if (s[1] > 0.05f) worst_face = std::max(worst_face, d);  // at least 5 cm from any edge
  }
  EXPECT_LT(worst, 0.02f * kHalf.maxCoeff());
  EXPECT_LT(worst_face, 0.008f * kHalf.maxCoeff());
  EXPECT_GT(OutwardShare(mesh), 0.99);
}

TEST(Poisson, OpenScanBalloonIsTrimmedByDensity) {
  // Upper hemisphere only: Poisson closes the hole with a smooth low-density cap far below.
  PointCloud cloud = SphereCloud(10000, true);
  PointCloud upper;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (cloud.points[i].z() > kCentre.z() + 0.1f) {
      upper.points.push_back(cloud.points[i]);
      upper.normals.push_back(cloud.normals[i]);
    }
  }
  auto lowest = [](const TriangleMesh& m) {
    float z = std::numeric_limits<float>::infinity();
    for (const auto& v : m.vertices) z = std::min(z, v.z());
    return z - kCentre.z();
  };
  PoissonOptions keep;
  keep.depth = 7;
  keep.density_quantile = 0;
  const TriangleMesh balloon = PoissonReconstruct(upper, keep);
  EXPECT_LT(lowest(balloon), -0.1f);  // the balloon reaches well below the samples
  PoissonOptions trim = keep;
  trim.density_quantile = 0.25;
  const TriangleMesh trimmed = PoissonReconstruct(upper, trim);
  EXPECT_GT(lowest(trimmed), 0.0f);  // what is left stays near the sampled cap
  EXPECT_LT(trimmed.vertices.size(), balloon.vertices.size());
}

TEST(Poisson, SensorPositionOrientsEstimatedNormals) {
  PointCloud plane;
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 40; ++j) plane.points.emplace_back(i * 0.01f, j * 0.01f, 0.001f * ((i * 7 + j * 3) % 5));
  }
  for (float side : {5.0f, -5.0f}) {
    PoissonOptions o;
    o.sensor_position = Eigen::Vector3f(0.2f, 0.2f, side);
    double radius = 0;
    const auto normals = EstimateOrientedNormals(plane, o, &radius);
    EXPECT_NEAR(radius, 0.04, 0.002);  // 4 x the 1 cm grid spacing (the z ripple adds a little)
    for (const auto& n : normals) ASSERT_GT(n.z() * side, 0.9f * std::abs(side));
  }
}

TEST(Poisson, RejectsBadInput) {
  PoissonOptions bad;
  bad.depth = 0;
  EXPECT_THROW(bad.Check(), OptionsError);
  bad = {};
  bad.density_quantile = 1;
  EXPECT_THROW(bad.Check(), OptionsError);
  PointCloud two;
  two.points = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THROW(PoissonReconstruct(two, {}), InputError);
  PointCloud zero = SphereCloud(100, true);
  zero.normals[5] = Eigen::Vector3f::Zero();
  EXPECT_THROW(PoissonReconstruct(zero, {}), InputError);
}

TEST(Poisson, MeshExportsThroughPlyAndGlb) {
  testing::TempDir dir;
  PoissonOptions o;
  o.depth = 6;
  const TriangleMesh mesh = PoissonReconstruct(SphereCloud(5000, true), o);
  WriteMeshFile(dir / "m.ply", mesh);
  const TriangleMesh back = ReadPlyMesh(dir / "m.ply");
  EXPECT_EQ(back.vertices, mesh.vertices);
  EXPECT_EQ(back.colors, mesh.colors);
  EXPECT_EQ(back.triangles, mesh.triangles);
  MeshFileOptions draco;
  draco.glb.draco = true;
  WriteMeshFile(dir / "m.glb", mesh);
  WriteMeshFile(dir / "d.glb", mesh, draco);
  EXPECT_LT(fs::file_size(dir / "d.glb") * 4, fs::file_size(dir / "m.glb"));
  EXPECT_THROW(WriteMeshFile(dir / "d.ply", mesh, draco), OptionsError);
  EXPECT_THROW(WriteMeshFile(dir / "m.obj", mesh), OptionsError);
  for (const char* name : {"m.glb", "d.glb"}) {
    std::string report;
    const int errors = testing_util::ValidatorErrors(dir / name, &report);
    if (errors < 0) GTEST_SKIP() << "node or tools/gltf-validator not installed (run scripts/setup)";
    EXPECT_EQ(errors, 0) << name << ":\n" << report;
  }
}


// Clouds Open3D's Poisson cannot take (it crashed on them) are refused before it is called.
TEST(Poisson, DegenerateCloudsAreInputErrors) {
  auto problem = [](const PointCloud& c) -> std::string {
    try {
      PoissonReconstruct(c, {});
    } catch (const InputError& e) {
      return e.what();
    }
    return "(accepted)";
  };
  PointCloud same;
  same.points.assign(500, Eigen::Vector3f(1, 2, 3));
  EXPECT_NE(problem(same).find("coincide"), std::string::npos) << problem(same);
  PointCloud line;
  for (int i = 0; i < 500; ++i) line.points.emplace_back(0.01f * i, 0.02f * i, 0);
  EXPECT_NE(problem(line).find("one line"), std::string::npos) << problem(line);
  PointCloud two = same;
  for (int i = 0; i < 250; ++i) two.points[i] = Eigen::Vector3f(5, 5, 5);
  EXPECT_NE(problem(two).find("one line"), std::string::npos) << problem(two);
  EXPECT_THROW(EstimateOrientedNormals(same, {}), InputError);
}

// Poisson runs in the cloud's unit frame: a sphere far from metres in scale or offset comes
// out as accurately (relative to its size) as the unit sphere.
TEST(Poisson, AnyFloatScaleAndOffsetWorks) {
  for (const double scale : {1e-15, 1e30}) {
    PointCloud c = SphereCloud(4000, false);
    for (auto& p : c.points) p = (p.cast<double>() * scale + Eigen::Vector3d::Constant(2 * scale)).cast<float>();
    PoissonOptions o;
    o.depth = 6;
    const TriangleMesh mesh = PoissonReconstruct(c, o);
    ASSERT_GT(mesh.triangles.size(), 1000u) << scale;
    double worst = 0;
    for (const auto& v : mesh.vertices) {
      const Eigen::Vector3d q = (v.cast<double>() - Eigen::Vector3d::Constant(2 * scale)) / scale;
      worst = std::max(worst, std::abs((q - kCentre.cast<double>()).norm() - kRadius));
    }
    EXPECT_LT(worst, 0.03) << scale;
  }
}

TEST(Poisson, DepthRangeIsWhatOpen3DAccepts) {
  PoissonOptions o;
  o.depth = 1;
  EXPECT_THROW(o.Check(), OptionsError);
  o.depth = 2;
  o.density_quantile = 0;
  EXPECT_GT(PoissonReconstruct(SphereCloud(500, true), o).triangles.size(), 0u);
}

}  // namespace
}  // namespace vitrine::cloud
