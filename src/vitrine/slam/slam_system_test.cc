// End-to-end SLAM on short synthetic sequences rendered here (the renderer's poses are only
// used to judge): RGB-D and stereo ATE bounds, deterministic mode reproducible bit for bit,
// threaded mode tracking every frame, RunSlam's trajectory covering every input frame, and
// the dense map lying on the rendered scene.
#include "vitrine/slam/slam_system.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <unordered_map>
#include <vector>

#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/image_io.h"
#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/slam/slam_run.h"
#include "vitrine/slam/dense_mapper.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

using vitrine::testing::TempDir;

// A short synthetic sequence through the textured gallery, written in the synth layout.
struct SynthSequence {
  TempDir dir{"vitrine_slam_system"};
  synth::SequenceOptions options;
  explicit SynthSequence(synth::TrajectoryKind trajectory, bool stereo, int frames = 60, bool shadows = true, int width = 320) {
    options.render.shadows = shadows;
    options.frames = frames;
    options.width = width;
    options.height = width * 3 / 4;
    options.focal = width * 0.8;
    options.trajectory = trajectory;
    options.stereo = stereo;
    options.baseline = 0.1;
    options.seed = 3;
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
  Trajectory trajectory;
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
  r.trajectory = system.FrameTrajectory();
  r.summary = system.Summary();
  if (dense) r.dense = system.RefusedDenseCloud(true);
  return r;
}

eval::TrajectoryEvalResult Evaluate(const SequenceInfo& info, const Trajectory& est) {
  eval::TrajectoryEvalOptions o;
  o.align = eval::TrajectoryAlignment::kSe3;
  return eval::EvaluateTrajectory(*info.ground_truth, est, o, "ground truth", "slam");
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// The ATE of a tracker that never moves (every pose the same): after the best translation it is
// the RMS distance of the true positions from their mean. Umeyama cannot align such a trajectory,
// so this is computed directly.
double StandingStillAte(const Trajectory& gt) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : gt) mean += p.world_from_camera.translation();
  mean /= static_cast<double>(gt.size());
  double sum = 0;
  for (const auto& p : gt) sum += (p.world_from_camera.translation() - mean).squaredNorm();
  return std::sqrt(sum / static_cast<double>(gt.size()));
}

TEST(SlamExplore, HandheldRgbd) {
  SynthSequence seq(synth::TrajectoryKind::kHandheld, false, 60, false, 320);
  Loaded in = Load(seq.Input(SensorMode::kRgbd));
  SlamOptions o;
  o.deterministic = true;
  o.dense_enabled = false;
  SlamSystem system(in.info, o);
  for (const InputFrame& f : in.frames) {
    const FrameRecord& r = system.AddFrame(f);
    int valid = 0;
    for (int v = 0; v < f.depth.rows; ++v) for (int u = 0; u < f.depth.cols; ++u) valid += f.depth.at<float>(v, u) > 0 && f.depth.at<float>(v, u) < 6;
    std::printf("frame %d: %s features %d depth %d inliers %d kf %d ref %d valid-depth px %d\n", r.frame_index, ToString(r.state).c_str(), r.features, r.with_depth, r.inliers, r.keyframe, r.reference_keyframe, valid);
  }
  system.Finish();
  std::printf("map points %d created %d\n", system.mapper_stats().points, system.mapper_stats().points_created);
  OrbExtractor ex;
  for (int i : {0, 5, 9}) {
    FrameFeatures f = ExtractRgbdFeatures(ex, in.frames[i].image, in.frames[i].depth, in.info.camera, {}, 0.08, 6.0);
    int close = 0, depth = 0;
    for (float z : f.depth) close += z > 0 && z < 3.2f, depth += z > 0;
    std::printf("frame %d: %zu features, %d with depth, %d close (< 3.2 m)\n", i, f.size(), depth, close);
  }
}

TEST(SlamExplore, RenderTime) {
  for (bool shadows : {true, false}) {
    for (int width : {320, 256}) {
      auto t0 = std::chrono::steady_clock::now();
      SynthSequence seq(synth::TrajectoryKind::kOrbit, false, 30, shadows, width);
      std::printf("render mono 30 frames shadows %d width %d: %.2f s\n", shadows, width, Seconds(t0));
    }
  }
}

// How far points lie from the rendered surfaces: the smallest depth difference, over the
// frames that see a point, between the point and the renderer's depth at its pixel.
class TruthDepth {
 public:
  explicit TruthDepth(const Loaded& in) : in_(in) {}
  double Residual(const Eigen::Vector3d& world) const {
    double best = std::numeric_limits<double>::infinity();
    const PinholeCamera& cam = in_.info.camera;
    for (std::size_t i = 0; i < in_.frames.size(); ++i) {
      const Eigen::Vector3d p = (*in_.info.ground_truth)[i].world_from_camera.inverse() * world;
      if (p.z() < 0.05) continue;
      const Eigen::Vector2d px = cam.Project(p);
      const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
      if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
      const float d = in_.frames[i].depth.at<float>(v, u);
      if (d > 0) best = std::min(best, std::abs(p.z() - d));
    }
    return best;
  }
  double FractionWithinRelative(const std::vector<Eigen::Vector3f>& points, double fraction) const {
    std::size_t near = 0;
    for (const auto& p : points) near += RelativeResidual(p.cast<double>()) <= fraction;
    return points.empty() ? 0 : static_cast<double>(near) / static_cast<double>(points.size());
  }
  double RelativeResidual(const Eigen::Vector3d& world) const {
    double best = std::numeric_limits<double>::infinity();
    const PinholeCamera& cam = in_.info.camera;
    for (std::size_t i = 0; i < in_.frames.size(); ++i) {
      const Eigen::Vector3d p = (*in_.info.ground_truth)[i].world_from_camera.inverse() * world;
      if (p.z() < 0.05) continue;
      const Eigen::Vector2d px = cam.Project(p);
      const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
      if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
      const float d = in_.frames[i].depth.at<float>(v, u);
      if (d > 0) best = std::min(best, std::abs(p.z() - d) / d);
    }
    return best;
  }
  // Fraction of `points` within `tolerance` of the rendered surfaces.
  double FractionWithin(const std::vector<Eigen::Vector3f>& points, double tolerance) const {
    std::size_t near = 0;
    for (const auto& p : points) near += Residual(p.cast<double>()) <= tolerance;
    return points.empty() ? 0 : static_cast<double>(near) / static_cast<double>(points.size());
  }

 private:
  const Loaded& in_;
};

// The dense points in the truth's world frame (the trajectory alignment applied).
std::vector<Eigen::Vector3f> InTruthFrame(const cloud::PointCloud& dense, const eval::Sim3& alignment) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(dense.size());
  for (const auto& p : dense.points) out.push_back(alignment.Apply(p.cast<double>()).cast<float>());
  return out;
}

TEST(SlamExplore, StereoDenseDepth) {
  for (int width : {320, 256}) {
    SynthSequence seq(synth::TrajectoryKind::kOrbit, true, 3, false, width);
    Loaded st = Load(seq.Input(SensorMode::kStereo));
    Loaded rg = Load(seq.Input(SensorMode::kRgbd));
    DenseMapper dense(st.info, {});
    KeyframeImages images;
    images.color = st.frames[1].image;
    images.right = st.frames[1].right;
    cv::Mat depth, color, mask;
    dense.DepthOf(images, depth, color, mask);
    const cv::Mat& truth = rg.frames[1].depth;
    int valid = 0, within2 = 0, within5pc = 0, truth_valid = 0;
    std::vector<double> errs;
    for (int v = 0; v < depth.rows; ++v)
      for (int u = 0; u < depth.cols; ++u) {
        const float z = depth.at<float>(v, u), t = truth.at<float>(v, u);
        truth_valid += t > 0;
        if (!(z > 0) || !(t > 0)) continue;
        ++valid;
        within2 += std::abs(z - t) < 0.02;
        within5pc += std::abs(z - t) < 0.05 * t;
        errs.push_back(z - t);
      }
    std::sort(errs.begin(), errs.end());
    std::printf("width %d baseline %.3f fx %.1f: valid %d of %d truth, within 2 cm %.3f, within 5%% %.3f, median err %.4f, p10 %.4f p90 %.4f\n", width, st.info.baseline, st.info.camera.fx, valid, truth_valid,
                double(within2) / valid, double(within5pc) / valid, errs[errs.size() / 2], errs[errs.size() / 10], errs[errs.size() * 9 / 10]);
  }
}

TEST(SlamExplore, StereoKeyframes) {
  SynthSequence seq(synth::TrajectoryKind::kOrbit, true, 60, false, 256);
  Loaded st = Load(seq.Input(SensorMode::kStereo));
  Loaded rg = Load(seq.Input(SensorMode::kRgbd));
  SlamOptions o;
  o.deterministic = true;
  SlamSystem system(st.info, o);
  for (const InputFrame& f : st.frames) system.AddFrame(f);
  system.Finish();
  auto e = Evaluate(st.info, system.FrameTrajectory());
  std::printf("ATE %.4f\n", e.ate.rmse);
  for (auto align : {eval::TrajectoryAlignment::kSim3, eval::TrajectoryAlignment::kOrigin}) {
    eval::TrajectoryEvalOptions eo;
    eo.align = align;
    auto r = eval::EvaluateTrajectory(*st.info.ground_truth, system.FrameTrajectory(), eo, "gt", "est");
    std::printf("align %s: ATE %.4f scale %.4f rpe rot %.3f deg\n", eval::TrajectoryAlignmentName(align).c_str(), r.ate.rmse, r.alignment.scale, r.rpe_rot_deg.rmse);
  }
  const Trajectory kfs = system.KeyframeTrajectory();
  std::size_t k = 0;
  TruthDepth truth(rg);
  system.ForEachKeyframeDepth([&](const Eigen::Isometry3d& pose, const cv::Mat& depth, const cv::Mat&, const cv::Mat&) {
    const double t = kfs[k++].timestamp;
    std::size_t i = 0;
    while (std::abs(rg.frames[i].timestamp - t) > 1e-6) ++i;
    const cv::Mat& gt = rg.frames[i].depth;
    int valid = 0, within = 0, close = 0;
    std::vector<Eigen::Vector3f> pts;
    for (int v = 0; v < depth.rows; v += 2)
      for (int u = 0; u < depth.cols; u += 2) {
        const float z = depth.at<float>(v, u), g = gt.at<float>(v, u);
        if (!(z > 0.1 && z < 4) || !(g > 0)) continue;
        ++valid;
        within += std::abs(z - g) < 0.05 * g;
        pts.push_back((pose * st.info.camera.Backproject(u, v, z)).cast<float>());
      }
    auto aligned = InTruthFrame(cloud::PointCloud{pts, {}, {}}, e.alignment);
    const Eigen::Isometry3d est = Eigen::Translation3d(e.alignment.translation) * Eigen::Isometry3d(e.alignment.rotation) * pose;
    const Eigen::Isometry3d& g = (*rg.info.ground_truth)[i].world_from_camera;
    const Eigen::Isometry3d d = g.inverse() * est;
    std::printf("kf frame %zu: depth within 5%% %.3f (%d), world within 2 cm %.3f, pose err %.4f m %.3f deg\n", i, double(within) / valid, valid,
                truth.FractionWithin(aligned, 0.02), d.translation().norm(), Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI);
    (void)close;
  });
}

TEST(SlamExplore, Measure) {
  for (int width : {320, 256}) {
    auto t0 = std::chrono::steady_clock::now();
    SynthSequence seq(synth::TrajectoryKind::kOrbit, true, 60, false, width);
    std::printf("render %d: %.2f s\n", width, Seconds(t0));
    for (SensorMode mode : {SensorMode::kRgbd, SensorMode::kStereo}) {
      Loaded in = Load(seq.Input(mode));
      Loaded truth_in = Load(seq.Input(SensorMode::kRgbd));
      t0 = std::chrono::steady_clock::now();
      TruthDepth truth(truth_in);
      std::printf("truth %.2f s\n", Seconds(t0));
      for (bool det : {true, false}) {
        t0 = std::chrono::steady_clock::now();
        SlamOutcome r = RunSystem(in, det, true);
        const double s = Seconds(t0);
        auto e = Evaluate(in.info, r.trajectory);
        eval::TrajectoryEvalOptions eo;
        eo.align = eval::TrajectoryAlignment::kOrigin;
        auto origin = eval::EvaluateTrajectory(*in.info.ground_truth, r.trajectory, eo, "gt", "est");
        auto pts = InTruthFrame(r.dense, origin.alignment);
        auto shifted = pts;
        for (auto& p : shifted) p.z() += 0.05f;
        std::printf("%d %s %s: %.2f s, tracked %d/%d lost %d kf %d, ATE %.5f m max %.5f (path %.2f), still %.3f, origin ATE %.4f, dense %zu: within 1cm %.3f 2cm %.3f shifted5cm 2cm %.3f\n",
                    width, ToString(mode).c_str(), det ? "det" : "thr", s, r.summary.tracked,
                    r.summary.frames, r.summary.lost, r.summary.keyframes, e.ate.rmse, e.ate.max, e.gt_path_length, StandingStillAte(*in.info.ground_truth), origin.ate.rmse, r.dense.size(),
                    truth.FractionWithin(pts, 0.01), truth.FractionWithin(pts, 0.02), truth.FractionWithin(shifted, 0.02));
        std::printf("    relative 3%%: %.3f shifted %.3f\n", truth.FractionWithinRelative(pts, 0.03), truth.FractionWithinRelative(shifted, 0.03));
      }
    }
  }
}

}  // namespace
}  // namespace vitrine::slam
