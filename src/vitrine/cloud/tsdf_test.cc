#include "vitrine/cloud/tsdf.h"

#include <gtest/gtest.h>

#include <map>
#include <random>

#include "vitrine/cloud/marching_cubes.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

// Depth map of a sphere (centre c, radius r) seen by `cam` at `pose`; 0 where the ray misses.
cv::Mat RenderSphere(const PinholeCamera& cam, const Eigen::Isometry3d& pose, const Eigen::Vector3d& c, double r) {
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  const Eigen::Vector3d o = pose.translation();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d ray_cam((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
      const Eigen::Vector3d d = (pose.linear() * ray_cam).normalized();
      const double b = d.dot(o - c), q = (o - c).squaredNorm() - r * r, disc = b * b - q;
      if (disc < 0) continue;
      const double s = -b - std::sqrt(disc);
      if (s <= 0) continue;
      depth.at<float>(v, u) = static_cast<float>(s * d.dot(pose.linear().col(2)));  // z along the optical axis
    }
  }
  return depth;
}

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = up.cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() << x, y, z;
  pose.translation() = eye;
  return pose;
}

PinholeCamera SmallCamera() {
  PinholeCamera cam;
  cam.width = 200;
  cam.height = 160;
  cam.fx = cam.fy = 180;
  cam.cx = 99.5;
  cam.cy = 79.5;
  return cam;
}

TEST(MarchingCubes, TableUsesExactlyTheCrossingEdges) {
  for (int ci = 1; ci < 255; ++ci) {
    const auto& tris = mc::CaseTriangles(ci);
    ASSERT_FALSE(tris.empty()) << ci;
    // Every crossing edge is used, no other edge is.
    std::array<int, 12> used{};
    for (const auto& t : tris) {
      for (auto e : t) ++used[e];
    }
    for (int e = 0; e < 12; ++e) {
      const bool crossing = ((ci >> mc::kEdgeCorners[e][0]) & 1) != ((ci >> mc::kEdgeCorners[e][1]) & 1);
      EXPECT_EQ(crossing, used[e] > 0) << "case " << ci << " edge " << e;
    }
  }
  EXPECT_TRUE(mc::CaseTriangles(0).empty());
  EXPECT_TRUE(mc::CaseTriangles(255).empty());
}

// Open (unpaired) directed edges of a triangle set: 0 for a closed, consistently oriented surface.
int OpenEdges(const std::vector<std::array<std::uint32_t, 3>>& triangles, int* duplicated) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  for (const auto& t : triangles) {
    for (int k = 0; k < 3; ++k) ++edges[{t[k], t[(k + 1) % 3]}];
  }
  int open = 0;
  *duplicated = 0;
  for (const auto& [e, n] : edges) {
    *duplicated += n != 1;
    open += !edges.count({e.second, e.first});
  }
  return open;
}

TEST(MarchingCubes, RandomFieldsGiveClosedOrientedSurfaces) {
  // Random signs inside a 10^3 grid whose border is positive: every surface is closed,
  // whatever the (ambiguous) configurations are.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> val(-1, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 10;
    std::vector<float> f(n * n * n);
    for (int z = 0; z < n; ++z) {
      for (int y = 0; y < n; ++y) {
        for (int x = 0; x < n; ++x) {
          const bool border = x == 0 || y == 0 || z == 0 || x == n - 1 || y == n - 1 || z == n - 1;
          float v = val(rng);
          if (v == 0) v = 0.5f;
          f[x + n * (y + n * z)] = border ? 1.0f : v;
        }
      }
    }
    std::vector<std::array<float, 3>> vertices;
    std::vector<std::array<std::uint32_t, 3>> triangles;
    mc::MarchDenseGrid(f, n, n, n, &vertices, &triangles);
    ASSERT_GT(triangles.size(), 100u);
    int duplicated = 0;
    EXPECT_EQ(OpenEdges(triangles, &duplicated), 0) << trial;
    EXPECT_EQ(duplicated, 0) << trial;
  }
}

TEST(Tsdf, SphereFromFourteenViewsIsAClosedAccurateSurface) {
  const PinholeCamera cam = SmallCamera();
  const Eigen::Vector3d centre(0.05, -0.02, 0.03);
  const double radius = 0.3;
  TsdfOptions opt;
  opt.voxel_size = 0.01;
  opt.truncation = 0.04;
  opt.allocation_stride = 1;
  TsdfVolume volume(opt);
  cv::Mat color(cam.height, cam.width, CV_8UC3, cv::Scalar(30, 60, 90));  // BGR
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> views = {
      {{1, 0, 0}, {0, 0, 1}}, {{-1, 0, 0}, {0, 0, 1}}, {{0, 1, 0}, {0, 0, 1}},
      {{0, -1, 0}, {0, 0, 1}}, {{0, 0, 1}, {0, 1, 0}}, {{0, 0, -1}, {0, 1, 0}}};
  // The 8 diagonal views as well: a voxel 3 cm inside is more than the 4 cm truncation
  // behind the surface along a 55-degree ray, so axis views alone leave it unobserved.
  for (int k = 0; k < 8; ++k) {
    views.push_back({Eigen::Vector3d(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1).normalized(), {0, 0, 1}});
  }
  for (const auto& [dir, up] : views) {
    const Eigen::Isometry3d pose = LookAt(centre + dir * 1.0, centre, up);
    volume.Integrate(RenderSphere(cam, pose, centre, radius), color, cam, pose);
  }
  EXPECT_GT(volume.block_count(), 100u);
  // Signed distance: outside positive, inside negative.
  const Eigen::Vector3i outside = ((centre + Eigen::Vector3d(radius + 0.02, 0, 0)) / 0.01).array().round().cast<int>();
  const Eigen::Vector3i inside = ((centre + Eigen::Vector3d(radius - 0.02, 0, 0)) / 0.01).array().round().cast<int>();
  EXPECT_GT(volume.SignedDistance(outside), 0.005f);
  EXPECT_LT(volume.SignedDistance(inside), -0.005f);

  const TriangleMesh mesh = volume.ExtractMesh();
  ASSERT_GT(mesh.triangles.size(), 5000u);
  mesh.Check();
  double max_err = 0, sum_err = 0;
  int outward = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3d d = mesh.vertices[i].cast<double>() - centre;
    const double err = std::abs(d.norm() - radius);
    max_err = std::max(max_err, err);
    sum_err += err;
    outward += mesh.normals[i].cast<double>().dot(d.normalized()) > 0.9;
    ASSERT_EQ(mesh.colors[i], (Rgb{90, 60, 30}));
  }
  EXPECT_LT(sum_err / mesh.vertices.size(), 0.002);  // mean error well under a voxel
  EXPECT_LT(max_err, 0.006);
  EXPECT_GT(outward, static_cast<int>(mesh.vertices.size() * 99 / 100));
  // Closed, manifold and consistently oriented: every directed edge has exactly one reverse twin.
  int duplicated = 0;
  EXPECT_EQ(OpenEdges(mesh.triangles, &duplicated), 0);
  EXPECT_EQ(duplicated, 0);
}

TEST(Tsdf, VolumeDoesNotDependOnTheThreadCount) {
  // The rays that allocate blocks are cast in parallel bands, the voxels updated in
  // parallel blocks: block ids, voxels and so the mesh must come out the same.
  const PinholeCamera cam = SmallCamera();
  const Eigen::Vector3d centre(0.05, -0.02, 0.03);
  cv::Mat color(cam.height, cam.width, CV_8UC3, cv::Scalar(30, 60, 90));
  auto fuse = [&](int threads) {
    TsdfOptions opt;
    opt.allocation_stride = 1;
    opt.threads = threads;
    TsdfVolume volume(opt);
    for (const Eigen::Vector3d& dir : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(-1, 0.2, 0), Eigen::Vector3d(0, 1, 0.3)}) {
      const Eigen::Isometry3d pose = LookAt(centre + dir.normalized(), centre, {0, 0, 1});
      volume.Integrate(RenderSphere(cam, pose, centre, 0.3), color, cam, pose);
    }
    return std::pair{volume.block_count(), volume.ExtractMesh()};
  };
  const auto [blocks1, mesh1] = fuse(1);
  for (int threads : {2, 3}) {
    const auto [blocks, mesh] = fuse(threads);
    EXPECT_EQ(blocks, blocks1) << threads;
    ASSERT_EQ(mesh.vertices.size(), mesh1.vertices.size()) << threads;
    ASSERT_GT(mesh.vertices.size(), 1000u);
    EXPECT_TRUE(mesh.vertices == mesh1.vertices) << threads;
    EXPECT_TRUE(mesh.triangles == mesh1.triangles) << threads;
  }
}

TEST(Tsdf, MaskedPixelsNeverEnterTheVolume) {
  const PinholeCamera cam = SmallCamera();
  const Eigen::Vector3d centre(0, 0, 0);
  const Eigen::Isometry3d pose = LookAt({0, 0, -1}, centre, {0, 1, 0});
  const cv::Mat depth = RenderSphere(cam, pose, centre, 0.3);
  cv::Mat mask(cam.height, cam.width, CV_8U, cv::Scalar(255));
  mask(cv::Rect(0, 0, cam.width / 2, cam.height)).setTo(0);  // left half: "a person"
  TsdfVolume volume;
  volume.Integrate(depth, {}, cam, pose, mask);
  const TriangleMesh mesh = volume.ExtractMesh();
  ASSERT_GT(mesh.vertices.size(), 100u);
  for (const auto& v : mesh.vertices) {
    const Eigen::Vector3d pc = pose.inverse() * v.cast<double>();
    EXPECT_GE(cam.fx * pc.x() / pc.z() + cam.cx, cam.width / 2 - 3.0);
  }
  EXPECT_THROW(volume.Integrate(depth, cv::Mat(3, 3, CV_8UC3), cam, pose), InputError);
  EXPECT_THROW(volume.Integrate(cv::Mat(), {}, cam, pose), InputError);
  TsdfOptions bad;
  bad.truncation = 0.001;
  EXPECT_THROW(TsdfVolume{bad}, OptionsError);
}


TEST(Tsdf, AFrameNeedingMoreBlocksThanTheCapIsRefusedBeforeAllocating) {
  const PinholeCamera cam = SmallCamera();
  const Eigen::Vector3d centre(0, 0, 0);
  const Eigen::Isometry3d pose = LookAt({0, 0, -1}, centre, {0, 1, 0});
  const cv::Mat depth = RenderSphere(cam, pose, centre, 0.3);
  TsdfOptions o;
  o.voxel_size = 0.001;  // a voxel far too small for the sphere's 0.3 m
  o.truncation = 0.004;
  o.max_blocks = 1000;
  TsdfVolume volume(o);
  EXPECT_THROW(volume.Integrate(depth, {}, cam, pose), OptionsError);
  EXPECT_EQ(volume.block_count(), 0u);
  o.voxel_size = 0.02;  // the same cap holds a sensible voxel
  o.truncation = 0.06;
  TsdfVolume coarse(o);
  coarse.Integrate(depth, {}, cam, pose);
  EXPECT_GT(coarse.block_count(), 0u);
  EXPECT_LE(coarse.block_count(), 1000u);
}

}  // namespace
}  // namespace vitrine::cloud
