#include "vitrine/slam/slam_run.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/cloud/cloud_io.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/eval/trajectory_report.h"
#include "vitrine/slam/map_io.h"

namespace vitrine::slam {

void SlamRunOptions::Check() const {
  sequence.Check();
  CheckOutputs();
}

void SlamRunOptions::CheckOutputs() const {
  slam.Check();
  ProblemList problems("slam options");
  problems.Require(!output.empty(), "-o (output folder) is required");
  problems.Require(mesh_voxel >= 0, "--mesh-voxel must not be negative");
  problems.ThrowIfAny();
}

Trajectory CompleteTrajectory(const std::vector<double>& stamps, const Trajectory& tracked) {
  Trajectory out;
  if (tracked.empty()) return out;
  std::size_t j = 0;
  Eigen::Isometry3d pose = tracked.front().world_from_camera;
  for (double t : stamps) {
    while (j < tracked.size() && tracked[j].timestamp <= t + 1e-9) pose = tracked[j++].world_from_camera;
    out.push_back({t, pose});
  }
  return out;
}

namespace {

Trajectory ToOriginalCamera(const Trajectory& trajectory, const Eigen::Isometry3d& rectified_from_camera) {
  if (rectified_from_camera.isApprox(Eigen::Isometry3d::Identity())) return trajectory;
  Trajectory out = trajectory;
  // world = first rectified camera; report the original camera, in the first original camera's frame.
  const Eigen::Isometry3d camera_from_rectified = rectified_from_camera.inverse();
  for (auto& p : out) p.world_from_camera = camera_from_rectified * p.world_from_camera * rectified_from_camera;
  return out;
}

// A reloaded map must come from the same camera and feature pyramid as the sequence.
void CheckMapFits(const MapFileInfo& map, const SequenceInfo& sequence, const SlamOptions& options, const fs::path& path) {
  auto close = [](double a, double b) { return std::abs(a - b) <= 1e-6 * std::max({1.0, std::abs(a), std::abs(b)}); };
  if (map.mode != sequence.mode) {
    throw InputError(path.string(), fmt::format("is a {} map but the sequence is {}", ToString(map.mode), ToString(sequence.mode)));
  }
  const PinholeCamera& a = map.camera;
  const PinholeCamera& b = sequence.camera;
  if (!close(a.fx, b.fx) || !close(a.fy, b.fy) || !close(a.cx, b.cx) || !close(a.cy, b.cy) || a.width != b.width || a.height != b.height) {
    throw InputError(path.string(), fmt::format("was made with camera fx {} fy {} cx {} cy {} ({}x{}) but the sequence's is fx {} fy {} "
                                                "cx {} cy {} ({}x{})",
                                                a.fx, a.fy, a.cx, a.cy, a.width, a.height, b.fx, b.fy, b.cx, b.cy, b.width, b.height));
  }
  const double baseline = sequence.mode == SensorMode::kStereo ? sequence.baseline : options.tracker.rgbd_virtual_baseline;
  if (!close(map.baseline, baseline)) {
    throw InputError(path.string(), fmt::format("was made with baseline {} m but this run uses {} m", map.baseline, baseline));
  }
  if (!close(map.scale_factor, options.tracker.features.scale_factor) || map.levels != options.tracker.features.levels) {
    throw InputError(path.string(), fmt::format("has features on a {}-level pyramid of scale {} but this run uses {} levels of {}",
                                                map.levels, map.scale_factor, options.tracker.features.levels,
                                                options.tracker.features.scale_factor));
  }
}

}  // namespace

SlamRunResult RunSlam(const SlamRunOptions& options) {
  options.Check();
  return RunSlam(options, OpenSequence(options.sequence));
}

SlamRunResult RunSlam(const SlamRunOptions& options, std::unique_ptr<Sequence> sequence) {
  options.CheckOutputs();
  const std::string source = sequence->info().description;
  SlamRunResult result;
  result.info = sequence->info();
  spdlog::info("SLAM on {} ({} mode{})", result.info.description, ToString(result.info.mode),
               options.slam.deterministic ? ", deterministic" : "");
  std::unique_ptr<SlamSystem> system_holder;
  if (!options.map.empty()) {
    LoadedMap loaded = ReadMap(options.map);
    CheckMapFits(loaded.info, result.info, options.slam, options.map);
    spdlog::info("relocalising in {} ({} keyframes, {} points)", options.map.string(), loaded.map.keyframes().size(),
                 loaded.map.points().size());
    system_holder = std::make_unique<SlamSystem>(result.info, options.slam, std::move(loaded.map));
  } else {
    system_holder = std::make_unique<SlamSystem>(result.info, options.slam);
  }
  SlamSystem& system = *system_holder;
  std::vector<double> stamps;
  {
    std::unique_ptr<Progress> progress;
    if (options.progress && result.info.frame_count > 0) {
      progress = std::make_unique<Progress>("slam", static_cast<std::size_t>(result.info.frame_count));
    }
    while (auto frame = sequence->Next()) {
      stamps.push_back(frame->timestamp);
      const FrameRecord& record = system.AddFrame(*frame);
      spdlog::debug("frame {} ({}): {}, {} features ({} with depth), {} map inliers{}", frame->index, frame->name,
                    ToString(record.state), record.features, record.with_depth, record.inliers, record.keyframe ? ", keyframe" : "");
      if (record.relocalised) spdlog::info("frame {} ({}): relocalised", frame->index, frame->name);
      if (progress) progress->Advance();
    }
  }
  if (stamps.empty()) throw InputError(source, "no frames were read");
  system.Finish();
  result.summary = system.Summary();
  {
    const MapperStats& m = system.mapper_stats();
    spdlog::debug("map points: {} created, {} culled, {} fused", m.points_created, m.points_culled, m.points_fused);
  }
  const Eigen::Isometry3d& rectified_from_camera = result.info.rectified_from_camera;
  result.trajectory = ToOriginalCamera(CompleteTrajectory(stamps, system.FrameTrajectory()), rectified_from_camera);
  if (result.trajectory.empty()) throw InputError(source, "no frame could be tracked (too little texture or depth)");
  const Trajectory keyframes = ToOriginalCamera(system.KeyframeTrajectory(), rectified_from_camera);

  const fs::path& out = options.output;
  EnsureDirectory(out);
  WriteTumTrajectory(out / "trajectory.txt", result.trajectory);
  WriteTumTrajectory(out / "keyframes.txt", keyframes);
  WriteMap(out / "map.vslam", system.map(),
           MakeMapFileInfo(result.info, options.slam.tracker.features, options.slam.tracker.rgbd_virtual_baseline));
  if (options.kitti_format) {
    Trajectory relative = result.trajectory;
    const Eigen::Isometry3d first_inverse = result.trajectory.front().world_from_camera.inverse();
    for (auto& p : relative) p.world_from_camera = first_inverse * p.world_from_camera;
    WriteKittiTrajectory(out / "trajectory_kitti.txt", relative);
  }
  if (options.slam.dense_enabled) {
    const cloud::PointCloud dense = system.RefusedDenseCloud(true);
    result.dense_points = dense.size();
    if (!dense.empty()) {
      WriteCloudFile(out / "dense_map.ply", dense);
      cloud::WriteGlb(out / "dense_map.glb", dense);
    }
    if (options.mesh) {
      cloud::TsdfOptions tsdf;
      tsdf.voxel_size = options.mesh_voxel > 0 ? options.mesh_voxel : (result.info.mode == SensorMode::kStereo ? 0.02 : 0.01);
      tsdf.truncation = 4 * tsdf.voxel_size;
      tsdf.max_depth = options.slam.dense.maps.max_depth;
      cloud::TsdfVolume volume(tsdf);
      const PinholeCamera& camera = system.dense_camera();
      system.ForEachKeyframeDepth([&](const Eigen::Isometry3d& pose, const cv::Mat& depth, const cv::Mat& color, const cv::Mat& mask) {
        cv::Mat bgr = color;
        if (color.type() == CV_8UC1) cv::cvtColor(color, bgr, cv::COLOR_GRAY2BGR);
        volume.Integrate(depth, bgr, camera, pose, mask);
      });
      const cloud::TriangleMesh mesh = volume.ExtractMesh();
      result.mesh_triangles = mesh.triangles.size();
      if (!mesh.triangles.empty()) {
        WriteMeshFile(out / "mesh.ply", mesh);
        cloud::WriteGlb(out / "mesh.glb", mesh);
      }
    }
  }
  nlohmann::json summary = {
      {"sequence", result.info.description},
      {"mode", ToString(result.info.mode)},
      {"frames", result.summary.frames},
      {"tracked", result.summary.tracked},
      {"lost", result.summary.lost},
      {"relocalisations", result.summary.relocalisations},
      {"keyframes", result.summary.keyframes},
      {"map_points", result.summary.map_points},
      {"loops", result.summary.loops},
      {"track_ms_median", result.summary.track_ms_median},
      {"track_ms_mean", result.summary.track_ms_mean},
      {"track_ms_max", result.summary.track_ms_max},
      {"mapper_ms_per_keyframe", result.summary.mapper_ms_per_keyframe},
      {"ba_ms_per_keyframe", result.summary.ba_ms_per_keyframe},
      {"dense_ms_per_keyframe", result.summary.dense_ms_per_keyframe},
      {"dense_points", result.dense_points},
      {"mesh_triangles", result.mesh_triangles},
      {"wall_seconds", result.summary.wall_seconds},
      {"deterministic", options.slam.deterministic},
  };
  if (result.info.ground_truth) {
    eval::TrajectoryEvalOptions eval_options;
    eval_options.max_dt = 0.02;
    result.evaluation = eval::EvaluateTrajectory(*result.info.ground_truth, result.trajectory, eval_options, "ground truth",
                                                 (out / "trajectory.txt").string());
    WriteImage(out / "trajectory.png", eval::RenderTrajectoryPlot(*result.evaluation));
    summary["ate_rmse_m"] = result.evaluation->ate.rmse;
    summary["ate_median_m"] = result.evaluation->ate.median;
    summary["ate_max_m"] = result.evaluation->ate.max;
    summary["rpe_trans_rmse_m"] = result.evaluation->rpe_trans.rmse;
    summary["rpe_rot_rmse_deg"] = result.evaluation->rpe_rot_deg.rmse;
    summary["path_length_m"] = result.evaluation->gt_path_length;
  }
  WriteFileAtomically(out / "summary.json", summary.dump(2) + "\n");
  return result;
}

std::string FormatSlamSummary(const SlamRunResult& r) {
  const SlamSummary& s = r.summary;
  std::string out;
  out += fmt::format("sequence          {}\n", r.info.description);
  out += fmt::format("frames            {} ({} tracked, {} lost, {} relocalisations)\n", s.frames, s.tracked, s.lost, s.relocalisations);
  out += fmt::format("keyframes         {}   map points {}   loops {}\n", s.keyframes, s.map_points, s.loops);
  out += fmt::format("tracking          {:.1f} ms/frame median, {:.1f} mean, {:.1f} max\n", s.track_ms_median, s.track_ms_mean, s.track_ms_max);
  out += fmt::format("local mapping     {:.1f} ms/keyframe (BA {:.1f})\n", s.mapper_ms_per_keyframe, s.ba_ms_per_keyframe);
  if (s.dense_keyframes > 0) {
    out += fmt::format("dense mapping     {:.1f} ms/keyframe, {} keyframes, {} local / {} global voxels, {:.1f} MiB\n",
                       s.dense_ms_per_keyframe, s.dense_keyframes, s.dense_local_voxels, s.dense_global_voxels,
                       s.dense_memory_bytes / 1048576.0);
  }
  out += fmt::format("wall              {:.2f} s ({:.1f} frames/s)\n", s.wall_seconds, s.wall_seconds > 0 ? s.frames / s.wall_seconds : 0.0);
  if (r.evaluation) {
    const auto& e = *r.evaluation;
    out += fmt::format("ATE (SE(3))       rmse {:.4f} m, median {:.4f}, mean {:.4f}, max {:.4f} ({} pairs, path {:.2f} m, {:.2f} %)\n",
                       e.ate.rmse, e.ate.median, e.ate.mean, e.ate.max, e.ate.count, e.gt_path_length,
                       e.gt_path_length > 0 ? 100 * e.ate.rmse / e.gt_path_length : 0.0);
    out += fmt::format("RPE (1 frame)     {:.4f} m, {:.3f} deg rmse\n", e.rpe_trans.rmse, e.rpe_rot_deg.rmse);
  }
  return out;
}

}  // namespace vitrine::slam
