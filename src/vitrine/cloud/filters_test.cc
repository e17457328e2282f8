#include "vitrine/cloud/filters.h"

#include <gtest/gtest.h>

#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/PointCloud.h>
#include <random>

#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

// Noisy planes and a sphere (surfaces like a depth camera sees) plus sparse outliers.
PointCloud SceneCloud(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  std::normal_distribution<float> noise(0, 0.002f);
  PointCloud cloud;
  for (std::size_t i = 0; i < n; ++i) {
    const float a = u(rng), b = u(rng);
    Eigen::Vector3f p;
    switch (i % 4) {
      case 0: p = {a * 2, b * 2, 0.5f + noise(rng)}; break;  // floor
      case 1: p = {a * 2, 0.3f + noise(rng), b}; break;      // wall
      case 2: {
        const float th = a * 6.2831853f, ph = std::acos(2 * b - 1);
        p = Eigen::Vector3f(std::sin(ph) * std::cos(th), std::sin(ph) * std::sin(th), std::cos(ph)) *
                (0.3f + noise(rng)) + Eigen::Vector3f(1, 1, 1);
        break;
      }
      default: p = {u(rng) * 2.5f - 0.2f, u(rng) * 2.5f - 0.2f, u(rng) * 1.5f}; break;  // clutter/outliers
    }
    cloud.points.push_back(p);
    cloud.colors.push_back({static_cast<std::uint8_t>(rng() % 256), static_cast<std::uint8_t>(rng() % 256),
                            static_cast<std::uint8_t>(rng() % 256)});
  }
  return cloud;
}

open3d::geometry::PointCloud ToOpen3D(const PointCloud& c) {
  open3d::geometry::PointCloud o;
  for (const auto& p : c.points) o.points_.push_back(p.cast<double>());
  for (const auto& k : c.colors) o.colors_.emplace_back(k.r / 255.0, k.g / 255.0, k.b / 255.0);
  for (const auto& n : c.normals) o.normals_.push_back(n.cast<double>());
  return o;
}

TEST(CellMap, InsertFindEraseGrow) {
  CellMap map(4);
  std::mt19937_64 rng(3);
  std::vector<std::uint64_t> keys;
  for (int i = 0; i < 5000; ++i) keys.push_back(PackCell(rng() % 2000 - 1000, rng() % 2000 - 1000, rng() % 50));
  for (std::uint32_t i = 0; i < keys.size(); ++i) map.FindOrInsert(keys[i], i);
  for (std::uint32_t i = 0; i < keys.size(); ++i) EXPECT_NE(map.Find(keys[i]), CellMap::kNone);
  for (std::uint32_t i = 0; i < keys.size(); i += 2) map.Erase(keys[i]);
  for (std::uint32_t i = 1; i < keys.size(); i += 2) EXPECT_NE(map.Find(keys[i]), CellMap::kNone) << i;
  for (std::uint32_t i = 0; i < keys.size(); i += 2) EXPECT_EQ(map.Find(keys[i]), CellMap::kNone) << i;
  EXPECT_EQ(UnpackCell(PackCell(-5, 7, -1000000)), Eigen::Vector3i(-5, 7, -1000000));
}

TEST(VoxelDownsample, SameVoxelsCentroidsAndColoursAsOpen3D) {
  const PointCloud cloud = SceneCloud(60000, 1);
  for (double vs : {0.01, 0.037}) {
    const PointCloud ours = VoxelDownsample(cloud, {vs});
    const auto theirs = ToOpen3D(cloud).VoxelDownSample(vs);
    ASSERT_EQ(ours.size(), theirs->points_.size()) << vs;
    ASSERT_EQ(ours.colors.size(), ours.size());
    open3d::geometry::KDTreeFlann tree(*theirs);
    std::vector<int> hit(ours.size(), 0);
    std::vector<int> idx(1);
    std::vector<double> d2(1);
    for (std::size_t i = 0; i < ours.size(); ++i) {
      ASSERT_EQ(tree.SearchKNN(Eigen::Vector3d(ours.points[i].cast<double>()), 1, idx, d2), 1);
      ASSERT_LT(std::sqrt(d2[0]), 1e-6) << i;
      ++hit[idx[0]];
      const Eigen::Vector3d c = theirs->colors_[idx[0]] * 255.0;
      EXPECT_LE(std::abs(c.x() - ours.colors[i].r), 0.5 + 1e-6);
      EXPECT_LE(std::abs(c.y() - ours.colors[i].g), 0.5 + 1e-6);
      EXPECT_LE(std::abs(c.z() - ours.colors[i].b), 0.5 + 1e-6);
    }
    EXPECT_EQ(std::count(hit.begin(), hit.end(), 1), static_cast<long>(hit.size()));  // one-to-one
  }
}

TEST(VoxelDownsample, SameResultForAnyThreadCountAndSparseClouds) {
  PointCloud cloud = SceneCloud(200000, 4);
  // Far-apart clusters: many tiles holding a few points each.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> far(-50, 50);
  for (int i = 0; i < 3000; ++i) {
    cloud.points.emplace_back(far(rng), far(rng), far(rng));
    cloud.colors.push_back({1, 2, 3});
  }
  VoxelDownsampleOptions one{0.01};
  one.threads = 1;
  VoxelDownsampleOptions two = one;
  two.threads = 2;
  const PointCloud a = VoxelDownsample(cloud, one), b = VoxelDownsample(cloud, two);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.colors, b.colors);
  EXPECT_EQ(a.size(), ToOpen3D(cloud).VoxelDownSample(0.01)->points_.size());
  // Output order: by each voxel's first point, so the first point's voxel comes first.
  EXPECT_LT((a.points[0] - cloud.points[0]).norm(), 0.02f);
}

TEST(VoxelDownsample, ExactCentroidsOnAKnownGrid) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {0.2f, 0.2f, 0.2f}, {1, 1, 1}};
  cloud.colors = {{0, 0, 0}, {10, 20, 31}, {5, 5, 5}};
  const PointCloud out = VoxelDownsample(cloud, {1.0});  // origin -0.5: first two share voxel 0
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(out.points[0].isApprox(Eigen::Vector3f(0.1f, 0.1f, 0.1f)));
  EXPECT_EQ(out.colors[0], (Rgb{5, 10, 16}));
  EXPECT_EQ(out.points[1], Eigen::Vector3f(1, 1, 1));
  EXPECT_TRUE(VoxelDownsample(PointCloud{}, {0.1}).empty());
  EXPECT_THROW(VoxelDownsample(cloud, {0.0}), OptionsError);
  cloud.points[1].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(VoxelDownsample(cloud, {0.1}), InputError);
}

TEST(RadiusOutliers, IdenticalKeptSetToOpen3D) {
  const PointCloud cloud = VoxelDownsample(SceneCloud(80000, 2), {0.01});
  for (auto [nb, r] : {std::pair{16, 0.05}, std::pair{3, 0.02}, std::pair{1, 0.012}}) {
    const auto ours = RadiusOutlierInliers(cloud, {r, nb, 2});
    auto [filtered, theirs] = ToOpen3D(cloud).RemoveRadiusOutliers(nb, r);
    ASSERT_GT(ours.size(), 0u);
    ASSERT_LT(ours.size(), cloud.size()) << "test data must contain outliers";
    ASSERT_EQ(ours.size(), theirs.size()) << nb << " " << r;
    for (std::size_t i = 0; i < ours.size(); ++i) ASSERT_EQ(ours[i], theirs[i]) << i;
  }
  EXPECT_EQ(RemoveRadiusOutliers(cloud, {0.05, 16}).colors.size(), RadiusOutlierInliers(cloud, {0.05, 16}).size());
}

TEST(Normals, MatchOpen3DAndOrientTowardsViewpoint) {
  PointCloud cloud = VoxelDownsample(SceneCloud(60000, 3), {0.01});
  NormalOptions opt;
  const auto ours = EstimateNormals(cloud, opt);
  auto o3d = ToOpen3D(cloud);
  o3d.EstimateNormals(open3d::geometry::KDTreeSearchParamHybrid(opt.radius, opt.max_neighbours));
  ASSERT_EQ(o3d.normals_.size(), ours.size());
  std::size_t agree = 0;
  for (std::size_t i = 0; i < ours.size(); ++i) {
    EXPECT_NEAR(ours[i].norm(), 1.0, 1e-5);
    if (std::abs(ours[i].cast<double>().dot(o3d.normals_[i])) > 0.999) ++agree;
  }
  // Ties among equidistant 30th neighbours may differ; everything else agrees.
  EXPECT_GT(agree, ours.size() * 995 / 1000) << agree << " of " << ours.size();
  // Same eigen-solver as Open3D (FastEigen3x3), so even the arbitrary signs agree, and
  // the typical angle is at rounding level.
  std::size_t same_sign = 0;
  std::vector<double> angle;
  for (std::size_t i = 0; i < ours.size(); ++i) {
    const double d = ours[i].cast<double>().dot(o3d.normals_[i]);
    same_sign += d > 0.999;
    angle.push_back(std::acos(std::min(1.0, std::abs(d))));
  }
  EXPECT_GT(same_sign, ours.size() * 99 / 100);
  std::nth_element(angle.begin(), angle.begin() + angle.size() / 2, angle.end());
  EXPECT_LT(angle[angle.size() / 2], 1e-5);
  // Floor points (z = 0.5, x,y in [0,2]) seen from above get +z normals.
  opt.orient_towards = Eigen::Vector3f(1, 1, 5);
  const auto oriented = EstimateNormals(cloud, opt);
  int floor_points = 0, up = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud.points[i];
    if (std::abs(p.z() - 0.5f) < 0.004f && p.x() > 0.1f && p.x() < 1.9f && p.y() > 0.4f && p.y() < 0.5f) {
      ++floor_points;
      up += oriented[i].z() > 0.95f;
    }
  }
  EXPECT_GT(floor_points, 50);
  EXPECT_GT(up, floor_points * 9 / 10);
  // The scalar kernels pick the same neighbours as the AVX2 ones, on one thread or two.
  opt.simd = false;
  opt.threads = 1;
  const auto scalar = EstimateNormals(cloud, opt);
  ASSERT_EQ(scalar.size(), oriented.size());
  for (std::size_t i = 0; i < scalar.size(); ++i) ASSERT_EQ(scalar[i], oriented[i]) << i;
}


// A plane of points around 1e20 with a radius that holds them all: the squared radius is +inf
// in float, which used to select the AVX2 kernels' +inf padding too and overrun their buffers
// (heap corruption; AddressSanitizer reports it).
TEST(Normals, HugeCoordinatesAndRadiusGiveThePlaneNormalOnBothKernels) {
  PointCloud cloud;
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 40; ++j) cloud.points.emplace_back(1e20f + i * 1e18f, 1e20f + j * 1e18f, 3e20f);
  }
  // 1601 candidates: the last vector of 8 holds 7 padding slots, which +inf padding let through.
  cloud.points.emplace_back(1.5e20f, 1.5e20f, 3e20f);
  NormalOptions opt;
  opt.radius = 1e21;
  opt.max_neighbours = 30;
  for (bool simd : {true, false}) {
    opt.simd = simd;
    const auto normals = EstimateNormals(cloud, opt);
    ASSERT_EQ(normals.size(), cloud.size());
    for (std::size_t i = 0; i < normals.size(); ++i) ASSERT_NEAR(std::abs(normals[i].z()), 1.0f, 1e-4f) << i << " simd " << simd;
  }
}

TEST(Filters, GridsTooFineForTheExtentAreInputErrorsNotUndefinedCasts) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 1, 1}, {1e6f, 0, 0}};
  // A voxel / radius whose grid would need more than 2^20 cells per axis names the extent.
  try {
    VoxelDownsample(cloud, {1e-9});
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("too small for the cloud's extent"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RemoveRadiusOutliers(cloud, {1e-9, 2}), InputError);
  NormalOptions no;
  no.radius = 1e-9;
  EXPECT_THROW(EstimateNormals(cloud, no), InputError);
  // A denormal radius makes 1 / cell infinite and 0 * inf NaN: refused too, not cast to int.
  EXPECT_THROW(RemoveRadiusOutliers(cloud, {1e-320, 2}), InputError);
  no.radius = 1e-320;
  EXPECT_THROW(EstimateNormals(cloud, no), InputError);
}

}  // namespace
}  // namespace vitrine::cloud
