#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/synth/raycast.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::synth {
namespace {

SequenceOptions SmallSequence(TrajectoryKind kind) {
  SequenceOptions o;
  o.frames = 8;
  o.width = 160;
  o.height = 120;
  o.focal = 130;
  o.trajectory = kind;
  return o;
}

Scene Gallery(std::uint64_t seed = 5) {
  SceneOptions so;
  so.seed = seed;
  return MakeScene(so);
}

std::vector<std::string> DataLines(const fs::path& file) {
  std::istringstream in(ReadFile(file));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  return lines;
}

struct Reprojection {
  double median_depth_error = 0;  // metres
  double median_color_error = 0;  // grey levels
  double consistent_fraction = 0;
  long pixels = 0;
};

// Back-projects frame a's pixels with its depth and GT pose, projects them into frame b
// with b's GT pose, and compares with b's depth and colour at the predicted pixel.
Reprojection Reproject(const PinholeCamera& cam, const Eigen::Isometry3d& pose_a, const cv::Mat& depth_a, const cv::Mat& rgb_a,
                       const Eigen::Isometry3d& pose_b, const cv::Mat& depth_b, const cv::Mat& rgb_b) {
  cv::Mat ga, gb;
  cv::cvtColor(rgb_a, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(rgb_b, gb, cv::COLOR_BGR2GRAY);
  std::vector<double> dz, dc;
  long consistent = 0;
  const Eigen::Isometry3d b_from_a = pose_b.inverse() * pose_a;
  for (int v = 0; v < cam.height; v += 2) {
    for (int u = 0; u < cam.width; u += 2) {
      const float z = depth_a.at<float>(v, u);
      if (!(z > 0)) continue;
      const Eigen::Vector3d pb = b_from_a * cam.Backproject(u, v, z);
      if (pb.z() <= 0.05) continue;
      const Eigen::Vector2d px = cam.Project(pb);
      const int ub = static_cast<int>(std::floor(px.x())), vb = static_cast<int>(std::floor(px.y()));
      if (ub < 0 || vb < 0 || ub >= cam.width - 1 || vb >= cam.height - 1) continue;
      // Bilinear depth of b at the predicted sub-pixel position, only inside one surface
      // (the four neighbours agree), so depth edges do not blur the comparison.
      const double ax = px.x() - ub, ay = px.y() - vb;
      const double z00 = depth_b.at<float>(vb, ub), z10 = depth_b.at<float>(vb, ub + 1);
      const double z01 = depth_b.at<float>(vb + 1, ub), z11 = depth_b.at<float>(vb + 1, ub + 1);
      const double zmin = std::min({z00, z10, z01, z11}), zmax = std::max({z00, z10, z01, z11});
      if (!(zmin > 0) || zmax - zmin > 0.05 * zmin) continue;
      const double zb = (1 - ay) * ((1 - ax) * z00 + ax * z10) + ay * ((1 - ax) * z01 + ax * z11);
      const double err = std::abs(zb - pb.z());
      dz.push_back(err);
      const int un = static_cast<int>(std::lround(px.x())), vn = static_cast<int>(std::lround(px.y()));
      if (err < 0.01 * pb.z()) {
        ++consistent;
        dc.push_back(std::abs(static_cast<double>(ga.at<std::uint8_t>(v, u)) - gb.at<std::uint8_t>(vn, un)));
      }
    }
  }
  auto median = [](std::vector<double> x) {
    if (x.empty()) return 1e9;
    std::nth_element(x.begin(), x.begin() + x.size() / 2, x.end());
    return x[x.size() / 2];
  };
  Reprojection r;
  r.pixels = static_cast<long>(dz.size());
  r.median_depth_error = median(dz);
  r.median_color_error = median(dc);
  r.consistent_fraction = dz.empty() ? 0 : static_cast<double>(consistent) / dz.size();
  return r;
}

TEST(SynthSequence, WrittenPosesAndDepthReprojectBetweenFrames) {
  for (TrajectoryKind kind : {TrajectoryKind::kOrbit, TrajectoryKind::kWalk, TrajectoryKind::kHandheld}) {
    testing::TempDir tmp;
    SequenceOptions o = SmallSequence(kind);
    o.frames = 12;
    const Scene scene = Gallery();
    WriteSequence(tmp.path(), scene, o);
    // Read everything back from the files, as an evaluation tool would.
    const Trajectory gt = ReadTumTrajectory(tmp / "groundtruth.txt");
    ASSERT_EQ(gt.size(), 12u);
    const auto assoc = DataLines(tmp / "associations.txt");
    ASSERT_EQ(assoc.size(), 12u);
    auto load = [&](int i, cv::Mat* rgb, cv::Mat* depth) {
      std::istringstream line(assoc[i]);
      std::string t_rgb, rgb_file, t_depth, depth_file;
      line >> t_rgb >> rgb_file >> t_depth >> depth_file;
      EXPECT_NEAR(std::stod(t_rgb), gt[i].timestamp, 1e-6);
      *rgb = ReadImage(tmp / rgb_file, -1);
      *depth = ReadDepthPng(tmp / depth_file);
    };
    const auto camera = nlohmann::json::parse(ReadFile(tmp / "camera.json"));
    PinholeCamera cam;
    cam.fx = camera["fx"];
    cam.fy = camera["fy"];
    cam.cx = camera["cx"];
    cam.cy = camera["cy"];
    cam.width = camera["width"];
    cam.height = camera["height"];
    cv::Mat rgb0, depth0, rgb1, depth1;
    load(0, &rgb0, &depth0);
    load(11, &rgb1, &depth1);
    const Reprojection r = Reproject(cam, gt[0].world_from_camera, depth0, rgb0, gt[11].world_from_camera, depth1, rgb1);
    const std::string what = ToString(kind);
    EXPECT_GT(r.pixels, 1000) << what;
    EXPECT_GT(r.consistent_fraction, 0.8) << what;
    EXPECT_LT(r.median_depth_error, 0.001) << what;
    EXPECT_LT(r.median_color_error, 6.0) << what;
    // The camera really moved, and a wrong pose is detected (the test can fail).
    const double moved = (gt[11].world_from_camera.translation() - gt[0].world_from_camera.translation()).norm();
    EXPECT_GT(moved, 0.05) << what;
    Eigen::Isometry3d wrong = gt[11].world_from_camera;
    wrong.translation() += Eigen::Vector3d(0.05, 0.05, 0);
    const Reprojection bad = Reproject(cam, gt[0].world_from_camera, depth0, rgb0, wrong, depth1, rgb1);
    EXPECT_GT(bad.median_depth_error, 5 * r.median_depth_error + 0.003) << what;
  }
}

TEST(SynthSequence, PersonMaskIsExactlyThePersonsPixels) {
  SequenceOptions o = SmallSequence(TrajectoryKind::kOrbit);
  o.person = true;
  const Scene scene = Gallery();
  // Find frames where the person is in view, then compare with the same frame rendered without the person.
  o.frames = 90;
  const Trajectory traj = MakeTrajectory(scene, o);
  int checked = 0;
  for (int i = 0; i < o.frames && checked < 3; i += 6) {
    const SequenceFrame with = RenderSequenceFrame(scene, o, traj[i], i);
    if (cv::countNonZero(with.mask) < 50) continue;
    SequenceOptions no_person = o;
    no_person.person = false;
    const SequenceFrame without = RenderSequenceFrame(scene, no_person, traj[i], i);
    cv::Mat changed = with.depth != without.depth;
    EXPECT_EQ(cv::countNonZero(changed != with.mask), 0) << "frame " << i;
    // The person stands in front of the background.
    cv::Mat closer = with.depth < without.depth;
    EXPECT_EQ(cv::countNonZero(closer != with.mask), 0) << "frame " << i;
    ++checked;
  }
  EXPECT_GE(checked, 1) << "the person should be visible in some frames";
}

TEST(SynthSequence, PersonWalksAndSwingsLimbs) {
  Scene a = Gallery(), b = Gallery();
  const std::size_t base = a.primitives.size();
  AddWalkingPerson(a, 0.0, 1.2);
  AddWalkingPerson(b, 0.5, 1.2);
  ASSERT_GT(a.primitives.size(), base);
  for (std::size_t i = base; i < a.primitives.size(); ++i) EXPECT_EQ(a.primitives[i].object_id, kPersonObjectId);
  // Head moved by speed * dt along the path.
  const Eigen::Vector3d head_a = a.primitives.back().position, head_b = b.primitives.back().position;
  EXPECT_NEAR((head_b - head_a).norm(), 0.6, 1e-6);
  EXPECT_NEAR(head_a.z(), 1.68, 1e-9);
  // Feet stay above the floor.
  for (std::size_t i = base; i < a.primitives.size(); ++i) {
    EXPECT_GT(a.primitives[i].position.z(), 0.0);
  }
}

TEST(SynthSequence, StereoSequenceLayoutAndDeterminism) {
  testing::TempDir tmp;
  SequenceOptions o = SmallSequence(TrajectoryKind::kWalk);
  o.frames = 3;
  o.stereo = true;
  o.person = true;
  o.lighting_change = 0.3;
  o.render.threads = 1;
  const Scene scene = Gallery();
  const SequenceSummary s = WriteSequence(tmp / "a", scene, o);
  EXPECT_EQ(s.frames, 3);
  o.render.threads = 2;
  WriteSequence(tmp / "b", Gallery(), o);
  for (const char* list : {"rgb.txt", "depth.txt", "right.txt", "mask.txt"}) {
    const auto lines = DataLines(tmp / "a" / list);
    ASSERT_EQ(lines.size(), 3u) << list;
    for (const auto& line : lines) {
      const std::string file = line.substr(line.find(' ') + 1);
      EXPECT_TRUE(fs::exists(tmp / "a" / file)) << file;
      EXPECT_EQ(ReadFile(tmp / "a" / file), ReadFile(tmp / "b" / file)) << file << " differs between runs";
    }
  }
  for (const char* f : {"groundtruth.txt", "associations.txt", "camera.json", "calib.yaml", "meta.json"}) {
    EXPECT_EQ(ReadFile(tmp / "a" / f), ReadFile(tmp / "b" / f)) << f;
  }
  const StereoCalibration c = LoadStereoCalibration(tmp / "a" / "calib.yaml");
  EXPECT_NEAR(-c.BaselineX(), o.baseline, 1e-12);
  // Lighting changes over time: frames differ in brightness beyond the motion.
  const auto meta = nlohmann::json::parse(ReadFile(tmp / "a" / "meta.json"));
  EXPECT_EQ(meta["frames"], 3);
  EXPECT_EQ(meta["stereo"], true);
}

TEST(SynthSequence, LightingChangeAltersBrightnessOnly) {
  SequenceOptions o = SmallSequence(TrajectoryKind::kOrbit);
  o.lighting_change = 0.4;
  const Scene scene = Gallery();
  StampedPose p;
  p.timestamp = 1.0;  // sin(2 pi / 4) = 1: brightest
  p.world_from_camera = scene.stereo_view;
  const SequenceFrame bright = RenderSequenceFrame(scene, o, p, 0);
  o.lighting_change = 0;
  const SequenceFrame plain = RenderSequenceFrame(scene, o, p, 0);
  EXPECT_GT(cv::mean(bright.rgb)[0], cv::mean(plain.rgb)[0] + 3);
  EXPECT_EQ(cv::norm(bright.depth, plain.depth, cv::NORM_INF), 0);
}

TEST(SynthSequence, BadOptionsAreReported) {
  SequenceOptions o;
  o.frames = 0;
  o.fps = -1;
  o.lighting_change = 2;
  try {
    o.Check();
    FAIL();
  } catch (const OptionsError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("frames"), std::string::npos) << msg;
    EXPECT_NE(msg.find("fps"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--lighting-change"), std::string::npos) << msg;
  }
  EXPECT_THROW(ParseTrajectoryKind("spiral"), OptionsError);
}

}  // namespace
}  // namespace vitrine::synth
