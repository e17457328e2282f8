// `vitrine slam`: stereo / RGB-D visual SLAM over a recorded sequence (TUM, EuRoC, KITTI,
// Vitrine synth output, side-by-side composite video) with a dense-mapping thread; writes the
// trajectory, keyframes, dense map (and mesh), a plot against ground truth and a summary.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <memory>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/slam/slam_run.h"

namespace vitrine::app {
namespace {

struct SlamArgs {
  std::string dataset = "tum";
  std::string path, mode, associations, calib, intrinsics;
  std::string output, map;
  double depth_scale = 5000;
  int first_frame = 0, max_frames = 0;
  int features = 1000;
  bool deterministic = false, kitti = false, mesh = false, no_dense = false;
  double mesh_voxel = 0;
  double max_depth = 6.0;
  double depth_noise = 3.0;
  std::uint64_t seed = 1;
};

void Run(const SlamArgs& a) {
  slam::SlamRunOptions o;
  o.sequence.kind = slam::ParseDatasetKind(a.dataset);
  o.sequence.path = a.path;
  if (!a.mode.empty()) {
    o.sequence.mode = slam::ParseSensorMode(a.mode);
  } else {
    const bool stereo_only = o.sequence.kind == slam::DatasetKind::kKitti || o.sequence.kind == slam::DatasetKind::kEuroc ||
                             o.sequence.kind == slam::DatasetKind::kComposite;
    o.sequence.mode = stereo_only ? slam::SensorMode::kStereo : slam::SensorMode::kRgbd;
  }
  o.sequence.associations = a.associations;
  o.sequence.calibration = a.calib;
  if (!a.intrinsics.empty()) {
    // The count (4, 8 or 9) is checked by SequenceOptions::Check.
    o.sequence.intrinsics =
        ParseNumbers(a.intrinsics, "--intrinsics", SplitList(a.intrinsics).size(), "fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]");
  }
  o.sequence.depth_scale = a.depth_scale;
  o.sequence.first_frame = a.first_frame;
  o.sequence.max_frames = a.max_frames;
  o.slam.tracker.features.features = a.features;
  o.slam.tracker.max_rgbd_depth = a.max_depth;
  o.slam.tracker.rgbd_depth_noise_scale = a.depth_noise;
  o.slam.tracker.seed = a.seed;
  o.slam.deterministic = a.deterministic;
  o.slam.dense_enabled = !a.no_dense;
  o.output = a.output;
  o.map = a.map;
  o.kitti_format = a.kitti;
  o.mesh = a.mesh;
  o.mesh_voxel = a.mesh_voxel;
  if (o.mesh && !o.slam.dense_enabled) throw OptionsError("--mesh needs the dense map (drop --no-dense)");
  const slam::SlamRunResult r = slam::RunSlam(o);
  fmt::print("{}", slam::FormatSlamSummary(r));
  spdlog::info("wrote {}", a.output);
}

}  // namespace

void RegisterSlamCommand(CLI::App& app) {
  auto a = std::make_shared<SlamArgs>();
  CLI::App* cmd = app.add_subcommand(
      "slam",
      "Stereo / RGB-D visual SLAM on a recorded sequence: tracking, local mapping (bundle adjustment) and a dense map; "
      "writes trajectory.txt (TUM, every frame), keyframes.txt, dense_map.ply/.glb, a plot against ground truth and summary.json");
  cmd->add_option("--dataset", a->dataset, "Sequence layout: tum, euroc, kitti, synth (vitrine synth sequence), composite (side-by-side video)")
      ->capture_default_str();
  cmd->add_option("path", a->path, "Dataset folder (composite: the video file)")->required();
  cmd->add_option("--mode", a->mode, "stereo or rgbd (default: rgbd for tum/synth, stereo otherwise)");
  cmd->add_option("--associations", a->associations, "TUM: 'rgb_t rgb depth_t depth' file (default: rgb.txt + depth.txt within 0.02 s)");
  cmd->add_option("--calib", a->calib, "Vitrine calibration YAML (composite: required; TUM: the RGB camera)");
  cmd->add_option("--intrinsics", a->intrinsics, "TUM: fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]");
  cmd->add_option("--depth-scale", a->depth_scale, "PNG depth units per metre")->capture_default_str();
  cmd->add_option("--first-frame", a->first_frame, "Skip this many frames")->capture_default_str();
  cmd->add_option("--max-frames", a->max_frames, "Stop after this many frames (0: all)")->capture_default_str();
  cmd->add_option("--features", a->features, "ORB features per image")->capture_default_str();
  cmd->add_option("--max-depth", a->max_depth, "RGB-D depth beyond this is ignored [m]")->capture_default_str();
  cmd->add_option("--depth-noise", a->depth_noise, "RGB-D: depth noise as a multiple of the Kinect model (weight of depth vs pixels)")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "RANSAC seed")->capture_default_str();
  cmd->add_flag("--deterministic", a->deterministic, "One thread, fixed order: the same trajectory every run");
  cmd->add_flag("--kitti", a->kitti, "Also write trajectory_kitti.txt (KITTI format, first frame = identity)");
  cmd->add_flag("--mesh", a->mesh, "Also write a TSDF mesh of the keyframes (mesh.ply, mesh.glb)");
  cmd->add_option("--mesh-voxel", a->mesh_voxel, "TSDF voxel [m] (0: 1 cm RGB-D, 2 cm stereo)")->capture_default_str();
  cmd->add_flag("--no-dense", a->no_dense, "Skip the dense-mapping thread");
  cmd->add_option("--map", a->map, "A map.vslam of an earlier run: relocalise in that room and continue its map");
  cmd->add_option("-o,--output", a->output, "Output folder")->required();
  cmd->callback([a] { Run(*a); });
}

}  // namespace vitrine::app
