#include "vitrine/cloud/voxel_map.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

PinholeCamera Cam() {
  PinholeCamera cam;
  cam.width = 160;
  cam.height = 120;
  cam.fx = cam.fy = 120;
  cam.cx = 79.5;
  cam.cy = 59.5;
  return cam;
}

// Wall at z = 2.02 m; optionally a "person" (pixels in `person`) at 1.02 m.
cv::Mat Frame(const cv::Rect& person = {}) {
  cv::Mat depth(120, 160, CV_32F, cv::Scalar(2.02f));
  if (person.area() > 0) depth(person).setTo(1.02f);
  return depth;
}

Eigen::Isometry3d Pose(double x) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.translation().x() = x;
  return p;
}

std::size_t CountNear(const PointCloud& c, float z) {
  std::size_t n = 0;
  for (const auto& p : c.points) n += std::abs(p.z() - z) < 0.1f;
  return n;
}

TEST(LocalGlobalMap, MemoryIsFlatWhenTheSameRoomIsSeenAgain) {
  LocalGlobalMap map;
  const cv::Mat depth = Frame();
  cv::Mat color(120, 160, CV_8UC3, cv::Scalar(10, 20, 30));
  std::size_t memory_at_50 = 0, voxels_at_50 = 0;
  for (int f = 0; f < 200; ++f) {
    map.AddFrame(depth, color, Cam(), Pose(0.05 * (f % 4)));
    if (f == 49) {
      memory_at_50 = map.stats().memory_bytes;
      voxels_at_50 = map.stats().local_voxels + map.stats().global_voxels;
    }
  }
  const MapStats s = map.stats();
  EXPECT_EQ(s.frames, 200u);
  EXPECT_EQ(s.local_voxels + s.global_voxels, voxels_at_50);
  EXPECT_EQ(s.memory_bytes, memory_at_50);
  EXPECT_GT(s.global_voxels, 100u);
  EXPECT_GT(s.local_voxels, s.global_voxels * 5);  // 1 cm vs 5 cm (local limited by the pixel density)
  const PointCloud global = map.global().ToPointCloud();
  ASSERT_FALSE(global.empty());
  EXPECT_EQ(global.colors[0], (Rgb{30, 20, 10}));
  EXPECT_EQ(CountNear(global, 2.02f), global.size());
}

TEST(LocalGlobalMap, MaskedPersonNeverEntersAndSeenThroughVoxelsAreRemoved) {
  const cv::Rect person(60, 30, 40, 60);
  // Masked person: nothing at 1.02 m.
  {
    LocalGlobalMap map;
    cv::Mat keep(120, 160, CV_8U, cv::Scalar(255));
    keep(person).setTo(0);
    map.AddFrame(Frame(person), {}, Cam(), Pose(0), keep);
    EXPECT_EQ(CountNear(map.local().ToPointCloud(), 1.02f), 0u);
    EXPECT_GT(CountNear(map.local().ToPointCloud(), 2.02f), 1000u);
  }
  // Unmasked person who walks away: the wall seen behind later removes them.
  {
    LocalGlobalMap map;
    for (int f = 0; f < 3; ++f) map.AddFrame(Frame(person), {}, Cam(), Pose(0));
    ASSERT_GT(CountNear(map.local().ToPointCloud(), 1.02f), 100u);
    ASSERT_GT(CountNear(map.global().ToPointCloud(), 1.02f), 10u);
    for (int f = 0; f < 5; ++f) map.AddFrame(Frame(), {}, Cam(), Pose(0));
    EXPECT_EQ(CountNear(map.local().ToPointCloud(), 1.02f), 0u);
    EXPECT_EQ(CountNear(map.global().ToPointCloud(), 1.02f), 0u);
    EXPECT_GT(map.stats().removed_free, 100u);
    EXPECT_GT(CountNear(map.local().ToPointCloud(), 2.02f), 1000u);  // the wall stays
  }
}

TEST(LocalGlobalMap, LocalMapFollowsTheKeyframeGlobalKeepsEverything) {
  LocalGlobalMapOptions opt;
  opt.local_radius = 4.0;
  LocalGlobalMap map(opt);
  map.AddFrame(Frame(), {}, Cam(), Pose(0));
  const std::size_t local0 = map.local().size(), global0 = map.global().size();
  map.AddFrame(Frame(), {}, Cam(), Pose(20));  // far away: a new keyframe
  EXPECT_EQ(map.stats().keyframes, 2u);
  EXPECT_NEAR(static_cast<double>(map.local().size()), static_cast<double>(local0), local0 * 0.05);
  EXPECT_NEAR(static_cast<double>(map.global().size()), 2.0 * global0, global0 * 0.1);
  for (const auto& p : map.local().ToPointCloud().points) EXPECT_GT(p.x(), 15.0f);
  LocalGlobalMapOptions bad;
  bad.local.voxel_size = -1;
  EXPECT_THROW(LocalGlobalMap{bad}, OptionsError);
}

}  // namespace
}  // namespace vitrine::cloud
