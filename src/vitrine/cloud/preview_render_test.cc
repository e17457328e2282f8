#include "vitrine/cloud/preview_render.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

PinholeCamera Cam() { return {100, 100, 49.5, 39.5, 100, 80}; }

TEST(PreviewRender, PointLandsOnItsPixelAndTheNearerPointWins) {
  PointCloud cloud;
  cloud.points = {{0.1f, 0.0f, 2.0f}, {0.1f, 0.0f, 1.0f}, {0.1f, 0.0f, 3.0f}};
  cloud.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}};
  PreviewOptions o;
  o.point_radius = 0;
  const cv::Mat img = RenderPoints(cloud, Cam(), Eigen::Isometry3d::Identity(), o);
  // (0.1, 0, z) projects to u = 100 * 0.1 / z + 49.5: 54.5 (z 2), 59.5 (z 1), 52.8 (z 3); v = 39.5.
  EXPECT_TRUE(img.at<cv::Vec3b>(40, 60) == cv::Vec3b(0, 255, 0) || img.at<cv::Vec3b>(40, 59) == cv::Vec3b(0, 255, 0));
  // Same pixel, different depths: only the nearest shows.
  PointCloud stack;
  stack.points = {{0, 0, 3}, {0, 0, 1}, {0, 0, 2}};
  stack.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}};
  const cv::Mat s = RenderPoints(stack, Cam(), Eigen::Isometry3d::Identity(), o);
  EXPECT_EQ(s.at<cv::Vec3b>(40, 50), cv::Vec3b(0, 255, 0));
  EXPECT_THROW(RenderPoints(PointCloud{}, Cam(), Eigen::Isometry3d::Identity()), InputError);
}

TEST(PreviewRender, MeshQuadFillsItsProjectionWithInterpolatedColour) {
  TriangleMesh m;
  m.vertices = {{-1, -1, 2}, {1, -1, 2}, {1, 1, 2}, {-1, 1, 2}};
  m.colors = {{200, 100, 50}, {200, 100, 50}, {200, 100, 50}, {200, 100, 50}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  PreviewOptions o;
  o.shade = false;
  const cv::Mat img = RenderMesh(m, Cam(), Eigen::Isometry3d::Identity(), o);
  // The quad spans u, v in [49.5 - 50, 49.5 + 50] x [39.5 - 50, ...]: the whole 100x80 image.
  EXPECT_EQ(img.at<cv::Vec3b>(40, 50), cv::Vec3b(50, 100, 200));
  EXPECT_EQ(img.at<cv::Vec3b>(5, 5), cv::Vec3b(50, 100, 200));
  // A nearer small triangle in front occludes it.
  TriangleMesh both = m;
  both.vertices.push_back({-0.1f, -0.1f, 1});
  both.vertices.push_back({0.1f, -0.1f, 1});
  both.vertices.push_back({0, 0.1f, 1});
  both.colors.insert(both.colors.end(), 3, Rgb{0, 0, 255});
  both.triangles.push_back({4, 5, 6});
  const cv::Mat occ = RenderMesh(both, Cam(), Eigen::Isometry3d::Identity(), o);
  EXPECT_EQ(occ.at<cv::Vec3b>(40, 50), cv::Vec3b(255, 0, 0));
  EXPECT_THROW(RenderMesh(TriangleMesh{}, Cam(), Eigen::Isometry3d::Identity()), InputError);
}

TEST(PreviewRender, OrbitViewSeesTheWholeObject) {
  PointCloud cloud;
  for (int i = 0; i < 1000; ++i) {
    const float a = i * 0.37f, b = i * 0.11f;
    cloud.points.emplace_back(std::cos(a) * std::cos(b), std::sin(a) * std::cos(b), std::sin(b));
  }
  const PinholeCamera c = Cam();
  for (double az : {0.0, 90.0, 200.0}) {
    const Eigen::Isometry3d view = OrbitView(cloud.ComputeBounds(), c, az, 30);
    const Eigen::Isometry3d cw = view.inverse();
    for (const auto& p : cloud.points) {
      const Eigen::Vector3d q = cw * p.cast<double>();
      ASSERT_GT(q.z(), 0);
      const Eigen::Vector2d px = c.Project(q);
      EXPECT_GE(px.x(), -0.5);
      EXPECT_LE(px.x(), c.width - 0.5);
      EXPECT_GE(px.y(), -0.5);
      EXPECT_LE(px.y(), c.height - 0.5);
    }
  }
  EXPECT_THROW(OrbitView(Bounds{}, c, 0, 0), InputError);
}

}  // namespace
}  // namespace vitrine::cloud
