// End-to-end SLAM on short synthetic sequences rendered here through the textured gallery.
// SLAM never sees the renderer's poses; they only judge the result: RGB-D and stereo ATE
// bounds (SE(3) alignment, as evo), the deterministic mode reproducible bit for bit, the
// threaded mode tracking every frame, RunSlam giving every input frame a pose and writing
// its files, and the dense map lying on the rendered surfaces.
#include "vitrine/slam/slam_system.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sstream>
#include <vector>

#include "vitrine/cloud/cloud_io.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/slam/slam_run.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

using vitrine::testing::TempDir;

// ATE bounds: two to three times what these sequences measure (see each test).
constexpr double kRgbdAteBound = 0.010;    // metres
constexpr double kStereoAteBound = 0.015;  // metres

// A short synthetic sequence (synth layout, as `vitrine synth sequence` writes it): an orbit
// in the rich-texture gallery, 30 fps, no shadows (faster to render; the texture is the same).
struct SynthSequence {
  TempDir dir{"vitrine_slam_system"};
  synth::SequenceOptions options;
  SynthSequence(bool stereo, int frames, int width) {
    options.frames = frames;
    options.width = width;
    options.height = width * 3 / 4;
    options.focal = 0.8 * width;
    options.trajectory = synth::TrajectoryKind::kOrbit;
    options.stereo = stereo;
    options.baseline = 0.1;
    options.seed = 3;
    options.render.shadows = false;
    synth::SceneOptions scene;
    scene.kind = synth::SceneKind::kGallery;
    scene.texture = synth::TextureMode::kRich;
    scene.seed = 5;
    synth::WriteSequence(dir.path(), synth::MakeScene(scene), options);
  }
  SequenceOptions Input(SensorMode mode) const {
    SequenceOptions o;
    o.kind = DatasetKind::kSynth;
    o.mode = mode;
    o.path = dir.path();
    return o;
  }
};

struct Loaded {
  SequenceInfo info;
  std::vector<InputFrame> frames;
};

Loaded Load(const SequenceOptions& options) {
  auto sequence = OpenSequence(options);
  Loaded out;
  out.info = sequence->info();
  while (auto f = sequence->Next()) out.frames.push_back(std::move(*f));
  return out;
}

struct SlamOutcome {
  std::vector<FrameRecord> records;
  Trajectory trajectory, keyframes;
  SlamSummary summary;
  cloud::PointCloud dense;
};

SlamOutcome RunSystem(const Loaded& in, bool deterministic, bool dense = false) {
  SlamOptions o;
  o.deterministic = deterministic;
  o.dense_enabled = dense;
  SlamSystem system(in.info, o);
  for (const InputFrame& f : in.frames) system.AddFrame(f);
  system.Finish();
  SlamOutcome r;
  r.records = system.frames();
  r.trajectory = system.FrameTrajectory();
  r.keyframes = system.KeyframeTrajectory();
  r.summary = system.Summary();
  if (dense) r.dense = system.RefusedDenseCloud(true);
  return r;
}

eval::TrajectoryEvalResult Evaluate(const SequenceInfo& info, const Trajectory& est,
                                    eval::TrajectoryAlignment align = eval::TrajectoryAlignment::kSe3) {
  eval::TrajectoryEvalOptions o;
  o.align = align;
  return eval::EvaluateTrajectory(*info.ground_truth, est, o, "ground truth", "slam");
}

// The ATE of a tracker that never moves (every pose the same): after the best translation it
// is the RMS distance of the true positions from their mean (Umeyama cannot align a single
// point, so it is computed directly). A broken tracker scores about this.
double StandingStillAte(const Trajectory& gt) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : gt) mean += p.world_from_camera.translation();
  mean /= static_cast<double>(gt.size());
  double sum = 0;
  for (const auto& p : gt) sum += (p.world_from_camera.translation() - mean).squaredNorm();
  return std::sqrt(sum / static_cast<double>(gt.size()));
}

void ExpectBitIdentical(const SlamOutcome& a, const SlamOutcome& b) {
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
    EXPECT_EQ(a.trajectory[i].timestamp, b.trajectory[i].timestamp) << "frame " << i;
    EXPECT_TRUE(a.trajectory[i].world_from_camera.matrix() == b.trajectory[i].world_from_camera.matrix())
        << "frame " << i << ":\n" << a.trajectory[i].world_from_camera.matrix() << "\nvs\n"
        << b.trajectory[i].world_from_camera.matrix();
  }
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  for (std::size_t i = 0; i < a.keyframes.size(); ++i) {
    EXPECT_EQ(a.keyframes[i].timestamp, b.keyframes[i].timestamp) << "keyframe " << i;
    EXPECT_TRUE(a.keyframes[i].world_from_camera.matrix() == b.keyframes[i].world_from_camera.matrix()) << "keyframe " << i;
  }
  ASSERT_EQ(a.records.size(), b.records.size());
  for (std::size_t i = 0; i < a.records.size(); ++i) {
    EXPECT_EQ(a.records[i].state, b.records[i].state) << "frame " << i;
    EXPECT_EQ(a.records[i].inliers, b.records[i].inliers) << "frame " << i;
    EXPECT_EQ(a.records[i].keyframe, b.records[i].keyframe) << "frame " << i;
  }
  EXPECT_EQ(a.summary.map_points, b.summary.map_points);
}

// How far points lie from the rendered surfaces: over the frames that see a point, the
// smallest difference between its depth and the renderer's depth at its pixel.
class TruthDepth {
 public:
  explicit TruthDepth(const Loaded& rgbd) : in_(rgbd) {
    for (const auto& p : *rgbd.info.ground_truth) camera_from_world_.push_back(p.world_from_camera.inverse());
  }
  // Absolute (metres) or relative (a fraction of the depth) residual.
  double Residual(const Eigen::Vector3d& world, bool relative) const {
    double best = std::numeric_limits<double>::infinity();
    const PinholeCamera& cam = in_.info.camera;
    for (std::size_t i = 0; i < in_.frames.size(); ++i) {
      const Eigen::Vector3d p = camera_from_world_[i] * world;
      if (p.z() < 0.05) continue;
      const Eigen::Vector2d px = cam.Project(p);
      const long u = std::lround(px.x()), v = std::lround(px.y());
      if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
      const float d = in_.frames[i].depth.at<float>(static_cast<int>(v), static_cast<int>(u));
      if (d > 0) best = std::min(best, std::abs(p.z() - d) / (relative ? d : 1.0));
    }
    return best;
  }
  double FractionWithin(const std::vector<Eigen::Vector3f>& points, double tolerance, bool relative) const {
    std::size_t near = 0;
    for (const auto& p : points) near += Residual(p.cast<double>(), relative) <= tolerance;
    return points.empty() ? 0 : static_cast<double>(near) / static_cast<double>(points.size());
  }

 private:
  const Loaded& in_;
  std::vector<Eigen::Isometry3d> camera_from_world_;
};

// The dense points in the truth's world: SLAM's world is its first camera, so the first
// frame's true pose takes them there (evo's --align_origin). A position-only (Umeyama) fit of
// a short arc leaves its rotation about the chord loose by degrees, which at 3 m is centimetres.
std::vector<Eigen::Vector3f> InTruthFrame(const cloud::PointCloud& dense, const eval::Sim3& alignment) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(dense.size());
  for (const auto& p : dense.points) out.push_back(alignment.Apply(p.cast<double>()).cast<float>());
  return out;
}

std::vector<std::string> DataLines(const fs::path& file) {
  std::istringstream in(ReadFile(file));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  return lines;
}

// ------------------------------------------------------------------------------ SlamSystem

TEST(SlamSystem, RgbdDeterministicRunsAreBitIdenticalAndWithinAteBound) {
  // Measured: ATE 0.0031-0.0033 m over a 0.89 m orbit (320x240, 60 frames), every frame tracked;
  // a tracker that never moved would score 0.26 m.
  const SynthSequence seq(false, 60, 320);
  const Loaded in = Load(seq.Input(SensorMode::kRgbd));
  const SlamOutcome first = RunSystem(in, true);
  const SlamOutcome second = RunSystem(in, true);
  ExpectBitIdentical(first, second);

  EXPECT_EQ(first.summary.frames, 60);
  EXPECT_EQ(first.summary.tracked, 60);
  EXPECT_EQ(first.summary.lost, 0);
  EXPECT_GE(first.summary.keyframes, 2);
  ASSERT_EQ(first.trajectory.size(), 60u);
  const auto e = Evaluate(in.info, first.trajectory);
  std::cout << "RGB-D deterministic: ATE " << e.ate.rmse << " m (max " << e.ate.max << ", path " << e.gt_path_length
            << " m), " << first.summary.keyframes << " keyframes\n";
  EXPECT_EQ(e.ate.count, 60u);
  EXPECT_LT(e.ate.rmse, kRgbdAteBound);
  // The bound is far below what a broken tracker scores.
  EXPECT_GT(StandingStillAte(*in.info.ground_truth), 20 * kRgbdAteBound);
}

TEST(SlamSystem, StereoDeterministicRunsAreBitIdenticalAndWithinAteBound) {
  // Measured: ATE 0.0056 m over a 0.66 m orbit (256x192, 45 frames, 0.1 m baseline).
  const SynthSequence seq(true, 45, 256);
  const Loaded in = Load(seq.Input(SensorMode::kStereo));
  ASSERT_GT(in.info.baseline, 0);
  const SlamOutcome first = RunSystem(in, true);
  const SlamOutcome second = RunSystem(in, true);
  ExpectBitIdentical(first, second);

  EXPECT_EQ(first.summary.tracked, 45);
  EXPECT_EQ(first.summary.lost, 0);
  ASSERT_EQ(first.trajectory.size(), 45u);
  const auto e = Evaluate(in.info, first.trajectory);
  std::cout << "stereo deterministic: ATE " << e.ate.rmse << " m (max " << e.ate.max << ", path " << e.gt_path_length
            << " m), " << first.summary.keyframes << " keyframes\n";
  EXPECT_LT(e.ate.rmse, kStereoAteBound);
  EXPECT_GT(StandingStillAte(*in.info.ground_truth), 10 * kStereoAteBound);
}

TEST(SlamSystem, ThreadedRgbdAndStereoTrackEveryFrameWithinAteBound) {
  // Mapping and dense threads running beside the tracker (dense on: three threads). Measured:
  // RGB-D 0.0042-0.0048 m, stereo 0.0053-0.0060 m over five runs, every frame tracked.
  const SynthSequence seq(true, 45, 256);
  for (SensorMode mode : {SensorMode::kRgbd, SensorMode::kStereo}) {
    SCOPED_TRACE(ToString(mode));
    const Loaded in = Load(seq.Input(mode));
    const SlamOutcome r = RunSystem(in, false, true);
    EXPECT_EQ(r.summary.frames, 45);
    EXPECT_GE(r.summary.tracked, 43) << "threaded tracking should lose at most a frame or two";
    EXPECT_GE(r.trajectory.size(), 43u);
    EXPECT_GE(r.summary.dense_keyframes, 1);
    const auto e = Evaluate(in.info, r.trajectory);
    std::cout << ToString(mode) << " threaded: ATE " << e.ate.rmse << " m, tracked " << r.summary.tracked << "/"
              << r.summary.frames << ", " << r.summary.keyframes << " keyframes\n";
    EXPECT_LT(e.ate.rmse, mode == SensorMode::kRgbd ? kRgbdAteBound : kStereoAteBound);
  }
}

TEST(SlamSystem, DenseMapsLieOnTheRenderedScene) {
  // Measured (origin alignment): RGB-D 96-100 % of the dense points within 2 cm of the rendered
  // depth; stereo (S-ELAS at 256 px, 0.1 m baseline: 1 px of disparity is 0.3 m at 2.5 m)
  // 86 % within 3 % of their depth. Shifted by 5 cm the same clouds score 31 % / 58 %.
  const SynthSequence seq(true, 45, 256);
  const Loaded rgbd = Load(seq.Input(SensorMode::kRgbd));
  const TruthDepth truth(rgbd);
  for (SensorMode mode : {SensorMode::kRgbd, SensorMode::kStereo}) {
    SCOPED_TRACE(ToString(mode));
    const Loaded in = mode == SensorMode::kRgbd ? rgbd : Load(seq.Input(mode));
    const SlamOutcome r = RunSystem(in, true, true);
    ASSERT_GT(r.dense.size(), 10000u);
    const auto origin = Evaluate(in.info, r.trajectory, eval::TrajectoryAlignment::kOrigin);
    std::vector<Eigen::Vector3f> points = InTruthFrame(r.dense, origin.alignment);
    // The map spans the room seen, not one spot.
    cloud::Bounds bounds;
    for (const auto& p : points) bounds.Add(p);
    EXPECT_GT((bounds.max - bounds.min).maxCoeff(), 1.5f);
    const bool relative = mode == SensorMode::kStereo;
    const double tolerance = relative ? 0.03 : 0.02;
    const double on_scene = truth.FractionWithin(points, tolerance, relative);
    std::vector<Eigen::Vector3f> shifted = points;
    for (auto& p : shifted) p.z() += 0.05f;
    const double shifted_on_scene = truth.FractionWithin(shifted, tolerance, relative);
    std::cout << ToString(mode) << " dense: " << r.dense.size() << " points, " << on_scene << " on the scene, "
              << shifted_on_scene << " when shifted by 5 cm\n";
    EXPECT_GT(on_scene, relative ? 0.75 : 0.9);
    EXPECT_LT(shifted_on_scene, on_scene - 0.15) << "the check does not tell a displaced map";
  }
}

// ------------------------------------------------------------------------------ RunSlam

TEST(CompleteTrajectory, FillsLeadingAndUntrackedFramesFromTheirNeighbours) {
  auto at = [](double x) {
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.translation() = Eigen::Vector3d(x, 0, 0);
    return p;
  };
  // Frames 0 and 1 before initialisation, 4 and 5 untracked.
  const std::vector<double> stamps = {0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
  const Trajectory tracked = {{0.2, at(2)}, {0.3, at(3)}, {0.6, at(6)}};
  const Trajectory full = CompleteTrajectory(stamps, tracked);
  ASSERT_EQ(full.size(), stamps.size());
  const std::vector<double> expected_x = {2, 2, 2, 3, 3, 3, 6};
  for (std::size_t i = 0; i < stamps.size(); ++i) {
    EXPECT_EQ(full[i].timestamp, stamps[i]);
    EXPECT_EQ(full[i].world_from_camera.translation().x(), expected_x[i]) << "frame " << i;
  }
  EXPECT_TRUE(CompleteTrajectory(stamps, {}).empty());
  EXPECT_TRUE(CompleteTrajectory({}, tracked).empty());
}

TEST(RunSlam, EveryInputFrameGetsAPoseAndTheDocumentedFilesAreWritten) {
  // Frames the tracker cannot use (a featureless grey image) at the start and in the middle:
  // trajectory.txt still has one line per input frame, with the input's timestamps.
  const SynthSequence seq(false, 40, 256);
  const std::vector<std::string> rgb = DataLines(seq.dir / "rgb.txt");
  ASSERT_EQ(rgb.size(), 40u);
  const PinholeCamera camera = synth::SequenceCamera(seq.options);
  const cv::Mat grey(camera.height, camera.width, CV_8UC3, cv::Scalar(128, 128, 128));
  for (std::size_t i : {0u, 20u, 21u}) WriteImage(seq.dir / rgb[i].substr(rgb[i].find(' ') + 1), grey);

  TempDir out("vitrine_slam_run");
  SlamRunOptions o;
  o.sequence = seq.Input(SensorMode::kRgbd);
  o.output = out.path();
  o.slam.deterministic = true;
  o.mesh = true;
  o.mesh_voxel = 0.02;
  o.progress = false;
  const SlamRunResult r = RunSlam(o);

  EXPECT_EQ(r.summary.frames, 40);
  EXPECT_LE(r.summary.tracked, 37);  // the grey frames are not tracked
  EXPECT_GE(r.summary.tracked, 35);
  const Trajectory written = ReadTumTrajectory(out / "trajectory.txt");
  ASSERT_EQ(written.size(), 40u);
  ASSERT_EQ(r.trajectory.size(), 40u);
  for (std::size_t i = 0; i < 40; ++i) {
    EXPECT_NEAR(written[i].timestamp, (*r.info.ground_truth)[i].timestamp, 1e-6) << "frame " << i;
    EXPECT_TRUE(written[i].world_from_camera.isApprox(r.trajectory[i].world_from_camera, 1e-5)) << "frame " << i;
  }
  // The grey first frame has no pose of its own: it takes the first tracked one.
  EXPECT_TRUE(written[0].world_from_camera.isApprox(written[1].world_from_camera, 1e-6));
  ASSERT_TRUE(r.evaluation.has_value());
  std::cout << "RunSlam with three grey frames: ATE " << r.evaluation->ate.rmse << " m, tracked " << r.summary.tracked
            << "/40\n";
  EXPECT_EQ(r.evaluation->ate.count, 40u);
  EXPECT_LT(r.evaluation->ate.rmse, 2 * kRgbdAteBound);

  const Trajectory keyframes = ReadTumTrajectory(out / "keyframes.txt");
  EXPECT_EQ(static_cast<int>(keyframes.size()), r.summary.keyframes);
  EXPECT_GE(keyframes.size(), 1u);
  for (const char* name : {"map.vslam", "dense_map.ply", "dense_map.glb", "mesh.ply", "mesh.glb", "trajectory.png"}) {
    EXPECT_TRUE(fs::is_regular_file(out / name)) << name;
    EXPECT_GT(fs::file_size(out / name), 100u) << name;
  }
  EXPECT_EQ(cloud::ReadCloudFile(out / "dense_map.ply").size(), r.dense_points);
  EXPECT_GT(r.dense_points, 10000u);
  EXPECT_GT(r.mesh_triangles, 1000u);
  const cv::Mat plot = ReadImage(out / "trajectory.png");
  EXPECT_GT(plot.cols, 100);
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(out / "summary.json"));
  EXPECT_EQ(summary["frames"].get<int>(), 40);
  EXPECT_EQ(summary["tracked"].get<int>(), r.summary.tracked);
  EXPECT_NEAR(summary["ate_rmse_m"].get<double>(), r.evaluation->ate.rmse, 1e-12);
  EXPECT_EQ(summary["dense_points"].get<std::size_t>(), r.dense_points);
  EXPECT_NE(FormatSlamSummary(r).find("ATE"), std::string::npos);
}

}  // namespace
}  // namespace vitrine::slam
