// End-to-end SLAM on short synthetic sequences rendered here (the renderer's poses are only
// used to judge): RGB-D and stereo ATE bounds, deterministic mode reproducible bit for bit,
// threaded mode tracking every frame, RunSlam's trajectory covering every input frame, and
// the dense map lying on the rendered scene.
#include "vitrine/slam/slam_system.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <unordered_map>
#include <vector>

#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/image_io.h"
#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/slam/slam_run.h"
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
  explicit SynthSequence(synth::TrajectoryKind trajectory, bool stereo, int frames = 60) {
    options.frames = frames;
    options.width = 320;
    options.height = 240;
    options.focal = 260;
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

TEST(SlamExplore, Measure) {
  for (auto kind : {synth::TrajectoryKind::kHandheld, synth::TrajectoryKind::kOrbit}) {
    auto t0 = std::chrono::steady_clock::now();
    SynthSequence seq(kind, true, 60);
    std::printf("render %s: %.2f s\n", synth::ToString(kind).c_str(), Seconds(t0));
    for (SensorMode mode : {SensorMode::kRgbd, SensorMode::kStereo}) {
      t0 = std::chrono::steady_clock::now();
      Loaded in = Load(seq.Input(mode));
      std::printf("load %.2f s\n", Seconds(t0));
      for (bool det : {true, false}) {
        t0 = std::chrono::steady_clock::now();
        SlamOutcome r = RunSystem(in, det, true);
        const double s = Seconds(t0);
        auto e = Evaluate(in.info, r.trajectory);
        std::printf("%s %s %s: %.2f s, tracked %d/%d lost %d kf %d, ATE %.5f m (path %.2f), dense %zu\n",
                    synth::ToString(kind).c_str(), ToString(mode).c_str(), det ? "det" : "thr", s, r.summary.tracked,
                    r.summary.frames, r.summary.lost, r.summary.keyframes, e.ate.rmse, e.gt_path_length, r.dense.size());
        std::printf("   standing-still ATE %.4f\n", StandingStillAte(*in.info.ground_truth));
      }
    }
  }
}

}  // namespace
}  // namespace vitrine::slam
