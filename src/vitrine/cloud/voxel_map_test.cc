#include "vitrine/cloud/voxel_map.h"

#include <gtest/gtest.h>

#include <map>
#include <tuple>

#include "vitrine/cloud/backproject.h"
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

// 2 cm voxels that one miss removes (one miss outweighs one hit), for the carving tests.
VoxelMapOptions OneMissRemoves(int free_window) {
  VoxelMapOptions opt;
  opt.voxel_size = 0.02;
  opt.min_misses = 1;
  opt.miss_ratio = 0.5;
  opt.free_window = free_window;
  return opt;
}

TEST(VoxelMap, CentroidsHitsPerFrameAndBoundedWeight) {
  VoxelMapOptions opt;
  opt.voxel_size = 0.1;
  opt.min_hits = 2;
  opt.max_count = 4;
  VoxelMap map(opt);
  // Three points of one voxel (and one of another, in a negative-coordinate block) in one
  // frame: a single hit each, below min_hits.
  map.Insert({{0.01f, 0.02f, 0.03f}, {0.03f, 0.02f, 0.01f}, {0.05f, 0.05f, 0.05f}, {-0.25f, -0.05f, -0.35f}},
             {{30, 60, 90}, {30, 60, 90}, {60, 90, 120}, {1, 2, 3}});
  EXPECT_EQ(map.size(), 2u);
  EXPECT_TRUE(map.ToPointCloud().empty());
  map.Insert({{0.01f, 0.01f, 0.01f}, {-0.25f, -0.05f, -0.35f}}, {{0, 0, 0}, {1, 2, 3}});
  PointCloud c = map.ToPointCloud();
  ASSERT_EQ(c.size(), 2u);
  // Four points summed (the cap is applied to earlier frames only when a new frame starts).
  const std::size_t first = c.points[0].x() > 0 ? 0 : 1;
  EXPECT_NEAR(c.points[first].x(), 0.025f, 1e-6f);
  EXPECT_NEAR(c.points[first].z(), 0.025f, 1e-6f);
  EXPECT_EQ(c.colors[first], (Rgb{30, 53, 75}));
  EXPECT_EQ(c.points[1 - first], Eigen::Vector3f(-0.25f, -0.05f, -0.35f));
  // A voxel whose content moves follows it: earlier frames weigh at most max_count points.
  for (int f = 0; f < 40; ++f) map.Insert({{0.09f, 0.09f, 0.09f}}, {});
  c = map.ToPointCloud();
  EXPECT_NEAR(c.points[first].x(), 0.09f, 1e-3f);
}

// Points of one voxel that are not consecutive (the voxel spans several rows of a frame)
// come as several runs, which are summed before the voxel is updated: still one hit.
TEST(VoxelMap, RunsOfOneVoxelAreSummed) {
  VoxelMapOptions opt;
  opt.voxel_size = 0.1;
  VoxelMap map(opt);
  std::vector<Eigen::Vector3f> points;
  std::vector<Rgb> colors;
  for (int k = 0; k < 12; ++k) {  // alternating between two voxels, and a third one
    points.push_back(k % 2 ? Eigen::Vector3f(0.31f, 0.02f, 0.05f + 0.001f * k) : Eigen::Vector3f(0.01f + 0.002f * k, 0.02f, 0.03f));
    colors.push_back(k % 2 ? Rgb{200, 100, 0} : Rgb{static_cast<std::uint8_t>(10 * k), 60, 90});
  }
  points.push_back({-0.25f, 0.05f, 0.05f});
  colors.push_back({1, 2, 3});
  map.Insert(points, colors);
  ASSERT_EQ(map.size(), 3u);
  const PointCloud c = map.ToPointCloud();
  ASSERT_EQ(c.size(), 3u);
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (c.points[i].x() < 0) {
      EXPECT_NEAR(c.points[i].x(), -0.25f, 1e-6f);
    } else if (c.points[i].x() < 0.1f) {  // even k: x = 0.01 + 0.002 k, k = 0, 2, ..., 10
      EXPECT_NEAR(c.points[i].x(), 0.02f, 1e-6f);
      EXPECT_EQ(c.colors[i], (Rgb{50, 60, 90}));
    } else {  // odd k: z = 0.05 + 0.001 k, k = 1, 3, ..., 11
      EXPECT_NEAR(c.points[i].z(), 0.056f, 1e-6f);
      EXPECT_EQ(c.colors[i], (Rgb{200, 100, 0}));
    }
  }
  // One frame, one hit each: with min_hits 2 nothing is output after this frame.
  VoxelMapOptions two = opt;
  two.min_hits = 2;
  VoxelMap twice(two);
  twice.Insert(points, colors);
  EXPECT_TRUE(twice.ToPointCloud().empty());
  twice.Insert(points, colors);
  EXPECT_EQ(twice.ToPointCloud().size(), 3u);
}

TEST(VoxelMap, CarvingAfterAnInsertSkipsTheVoxelsItHit) {
  const VoxelMapOptions opt = OneMissRemoves(1);
  // A patch at 1 m straight ahead; the depth frame sees the wall at 2 m behind it.
  std::vector<Eigen::Vector3f> patch, elsewhere;
  for (int i = -5; i <= 5; ++i) {
    for (int j = -5; j <= 5; ++j) patch.emplace_back(0.01f * i, 0.01f * j, 1.0f);
  }
  elsewhere.emplace_back(5.0f, 5.0f, -3.0f);  // behind the camera: never tested
  const cv::Mat depth(120, 160, CV_32F, cv::Scalar(2.0f));
  const Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  VoxelMap map(opt);
  map.Insert(patch, {});
  const std::size_t n = map.size();
  ASSERT_GT(n, 20u);
  EXPECT_EQ(map.CarveFreeSpace(depth, Cam(), pose, {}, true), 0u);  // just hit by this frame
  EXPECT_EQ(map.size(), n);
  map.Insert(elsewhere, {});  // a later frame that does not see the patch
  EXPECT_EQ(map.CarveFreeSpace(depth, Cam(), pose, {}, true), n);
  EXPECT_EQ(map.size(), 1u);
  // Without the flag every voxel in view is tested.
  VoxelMap plain(opt);
  plain.Insert(patch, {});
  EXPECT_EQ(plain.CarveFreeSpace(depth, Cam(), pose), n);
}

TEST(VoxelMap, SeenFreeOnlyBeyondTheCellsFarSide) {
  // One point near the near face of a 2 cm cell centred at z = 1.01 m: the depth must lie
  // beyond the cell's far side (1.01 + half its diagonal, 1.0273) by the margin, wherever
  // in the cell the centroid is.
  VoxelMapOptions opt = OneMissRemoves(1);
  opt.free_margin = 0.05;
  opt.noise_sigmas = 0;
  const Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  for (const auto& [depth_m, free] : {std::pair{1.07f, false}, std::pair{1.085f, true}}) {
    VoxelMap map(opt);
    map.Insert({{0.005f, 0.005f, 1.001f}}, {});
    const cv::Mat depth(120, 160, CV_32F, cv::Scalar(depth_m));
    EXPECT_EQ(map.CarveFreeSpace(depth, Cam(), pose), free ? 1u : 0u) << depth_m;
  }
}

TEST(VoxelMap, CellsAtASilhouetteAreNotSeenThroughWhileTheObjectIsThere) {
  // A square patch at 1 m (points to +-0.104 m) before a wall at 2 m, seen straight on.
  // Its border cells (2 cm) stick out past its edge: on the right and at the bottom their
  // centres project into the pooled pixel after the patch's last, onto the wall. The
  // samples around a centre's projection still see the patch, so nothing is carved while
  // it is in view; once it is gone, all of it is.
  const VoxelMapOptions opt = OneMissRemoves(2);
  std::vector<Eigen::Vector3f> patch;
  for (int i = -50; i <= 50; ++i) {
    for (int j = -50; j <= 50; ++j) patch.emplace_back(0.00208f * i, 0.00208f * j, 1.0f);
  }
  PinholeCamera cam = Cam();
  cam.cx = 80.8;  // pooled (fx 60): the right cells' centres (x = 0.11) at column 47.25; the patch ends in column 46
  cam.cy = 60.8;
  cv::Mat with_patch(120, 160, CV_32F, cv::Scalar(2.0f));
  for (int v = 0; v < 120; ++v) {
    for (int u = 0; u < 160; ++u) {
      const double x = (u - cam.cx) / cam.fx, y = (v - cam.cy) / cam.fy;  // at z = 1
      if (std::abs(x) <= 0.104 && std::abs(y) <= 0.104) with_patch.at<float>(v, u) = 1.0f;
    }
  }
  const Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  VoxelMap map(opt);
  map.Insert(patch, {});
  const std::size_t n = map.size();
  ASSERT_EQ(n, 12u * 12u);  // cells -0.12 .. 0.12 in x and y
  EXPECT_EQ(map.CarveFreeSpace(with_patch, cam, pose), 0u);
  EXPECT_EQ(map.CarveFreeSpace(cv::Mat(120, 160, CV_32F, cv::Scalar(2.0f)), cam, pose), n);
}

TEST(VoxelMap, KeepWithinGivesMemoryBack) {
  VoxelMap map({.voxel_size = 0.01});
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 400; ++i) {
    for (int j = 0; j < 400; ++j) pts.emplace_back(i * 0.01f + 0.005f, j * 0.01f + 0.005f, 1.0f);
  }
  map.Insert(pts, {});
  EXPECT_EQ(map.size(), pts.size());
  const std::size_t before = map.MemoryBytes();
  const std::size_t removed = map.KeepWithin({0.5f, 0.5f, 1.0f}, 0.5);
  EXPECT_EQ(removed, pts.size() - map.size());
  EXPECT_NEAR(static_cast<double>(map.size()), M_PI * 50 * 50, 300);
  EXPECT_LT(map.MemoryBytes(), before / 4);
  for (const auto& p : map.ToPointCloud().points) EXPECT_LE((p - Eigen::Vector3f(0.5f, 0.5f, 1.0f)).norm(), 0.5f);
  // The map still works after its blocks were renumbered.
  map.Insert(pts, {});
  EXPECT_EQ(map.size(), pts.size());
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

// Voxel cell -> (centroid, colour) of a map's points.
std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3f, Rgb>> ByCell(const PointCloud& c, double voxel) {
  std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3f, Rgb>> out;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3f s = c.points[i] / static_cast<float>(voxel);
    out[{static_cast<int>(std::floor(s.x())), static_cast<int>(std::floor(s.y())), static_cast<int>(std::floor(s.z()))}] = {
        c.points[i], c.colors[i]};
  }
  return out;
}

void ExpectSameMap(const PointCloud& got, const PointCloud& want, double voxel) {
  const auto a = ByCell(got, voxel), b = ByCell(want, voxel);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), got.size());  // one centroid per voxel
  for (auto ia = a.begin(), ib = b.begin(); ia != a.end(); ++ia, ++ib) {
    ASSERT_EQ(ia->first, ib->first);
    EXPECT_LT((ia->second.first - ib->second.first).norm(), 1e-5f);
    EXPECT_EQ(ia->second.second, ib->second.second);
  }
}

// The frame update builds runs of pixels while back-projecting, in parallel bands: the
// maps must be what back-projecting the frame and inserting its points gives.
TEST(LocalGlobalMap, FrameUpdateEqualsBackProjectionThenInsert) {
  const PinholeCamera cam = Cam();
  cv::Mat depth(120, 160, CV_32F), color(120, 160, CV_8UC3), keep(120, 160, CV_8U, cv::Scalar(255));
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      // A slanted wall with a bump, some holes and a masked patch.
      const double bump = std::exp(-((u - 60) * (u - 60) + (v - 50) * (v - 50)) / 200.0);
      depth.at<float>(v, u) = (u * 7 + v * 3) % 23 == 0 ? 0.0f : static_cast<float>(1.2 + 0.004 * u + 0.002 * v - 0.3 * bump);
      color.at<cv::Vec3b>(v, u) = cv::Vec3b(static_cast<std::uint8_t>(u), static_cast<std::uint8_t>(v * 2),
                                            static_cast<std::uint8_t>((u * v) % 251));
    }
  }
  keep(cv::Rect(100, 70, 20, 30)).setTo(0);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  pose.translation() = Eigen::Vector3d(0.3, -0.2, 0.15);
  for (int global_stride : {1, 2}) {
    LocalGlobalMapOptions opt;
    opt.carve_free_space = false;
    opt.global_stride = global_stride;
    LocalGlobalMap map(opt);
    map.AddFrame(depth, color, cam, pose, keep);
    BackprojectOptions bp;
    bp.min_depth = opt.min_depth;
    bp.max_depth = opt.max_depth;
    VoxelMap local(opt.local), global(opt.global);
    const PointCloud points = DepthToCloud(depth, color, cam, bp, keep, pose);
    local.Insert(points.points, points.colors);
    bp.stride = global_stride;
    const PointCloud coarse = DepthToCloud(depth, color, cam, bp, keep, pose);
    global.Insert(coarse.points, coarse.colors);
    ASSERT_GT(local.size(), 3000u);
    ExpectSameMap(map.local().ToPointCloud(), local.ToPointCloud(), opt.local.voxel_size);
    ExpectSameMap(map.global().ToPointCloud(), global.ToPointCloud(), opt.global.voxel_size);
  }
}

// With the free-space test too (its depth pooled inside the frame's bands), and with a
// pixel stride: the maps are what inserting the frame's points and carving with the
// frame gives, frame after frame.
TEST(LocalGlobalMap, FrameUpdateWithFreeSpaceEqualsInsertThenCarve) {
  const PinholeCamera cam = Cam();
  const cv::Rect person(60, 30, 40, 60);
  for (int stride : {1, 2}) {
    LocalGlobalMapOptions opt;
    opt.stride = stride;
    LocalGlobalMap map(opt);
    VoxelMap local(opt.local), global(opt.global);
    std::size_t removed = 0;
    for (int f = 0; f < 7; ++f) {
      const cv::Mat depth = f < 3 ? Frame(person + cv::Point(3 * f, 0)) : Frame();  // the person walks, then is gone
      const Eigen::Isometry3d pose = Pose(0.01 * f);
      map.AddFrame(depth, {}, cam, pose);
      BackprojectOptions bp;
      bp.min_depth = opt.min_depth;
      bp.max_depth = opt.max_depth;
      bp.stride = stride;
      const PointCloud points = DepthToCloud(depth, {}, cam, bp, {}, pose);
      local.Insert(points.points, points.colors);
      bp.stride = stride * opt.global_stride;
      const PointCloud coarse = DepthToCloud(depth, {}, cam, bp, {}, pose);
      global.Insert(coarse.points, coarse.colors);
      if (f > 0) removed += local.CarveFreeSpace(depth, cam, pose, {}, true) + global.CarveFreeSpace(depth, cam, pose, {}, true);
      ExpectSameMap(map.local().ToPointCloud(), local.ToPointCloud(), opt.local.voxel_size);
      ExpectSameMap(map.global().ToPointCloud(), global.ToPointCloud(), opt.global.voxel_size);
    }
    EXPECT_GT(removed, 100u);
    EXPECT_EQ(map.stats().removed_free, removed);
  }
}


TEST(VoxelMap, InsertingBeyondTheBlockCapIsRefused) {
  VoxelMapOptions o;
  o.voxel_size = 0.01;
  o.max_blocks = 4;
  VoxelMap map(o);
  std::vector<Eigen::Vector3f> points;
  for (int i = 0; i < 10; ++i) points.emplace_back(0.1f * i, 0, 0);  // 10 blocks of 4 cm apart
  EXPECT_THROW(map.Insert(points, {}), OptionsError);
  o.max_blocks = 10;
  VoxelMap enough(o);
  enough.Insert(points, {});
  EXPECT_EQ(enough.size(), 10u);
}

}  // namespace
}  // namespace vitrine::cloud
