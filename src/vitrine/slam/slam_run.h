#pragma once
// `vitrine slam`: a sequence through the SLAM system, with progress, and its outputs:
//   trajectory.txt        TUM format, one line per input frame
//   trajectory_kitti.txt  (kitti_format) KITTI format, one line per input frame, first = identity
//   keyframes.txt         TUM format, the keyframes' final poses
//   map.vslam             the sparse map (slam/map_io.h: versioned, checksummed), for relocalisation
//   dense_map.ply / .glb  the dense map (keyframes re-fused with their final poses)
//   mesh.ply / mesh.glb   (mesh) TSDF mesh of the keyframes
//   trajectory.png        top view against the ground truth (when the sequence has one)
//   summary.json          the summary table's figures and, with ground truth, ATE / RPE
// All written through the command's output transaction (atomically).
#include <optional>
#include <string>

#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/slam/sequence.h"
#include "vitrine/slam/slam_system.h"

namespace vitrine::slam {

struct SlamRunOptions {
  SequenceOptions sequence;
  SlamOptions slam;
  fs::path output;           // -o folder
  bool kitti_format = false;  // --kitti
  bool mesh = false;          // --mesh
  double mesh_voxel = 0;      // 0: from the scene (1 cm RGB-D, 2 cm stereo)
  bool progress = true;
  fs::path map;               // --map: a map.vslam to relocalise in and continue (empty: a new map)
  void Check() const;         // all options
  void CheckOutputs() const;  // all but the sequence's
};

struct SlamRunResult {
  SequenceInfo info;
  SlamSummary summary;
  Trajectory trajectory;  // every input frame
  std::optional<eval::TrajectoryEvalResult> evaluation;  // against the ground truth
  std::size_t dense_points = 0, mesh_triangles = 0;
};

SlamRunResult RunSlam(const SlamRunOptions& options);
// The same on a sequence given by the caller (options.sequence is not used).
SlamRunResult RunSlam(const SlamRunOptions& options, std::unique_ptr<Sequence> sequence);

// The summary table (frames tracked, keyframes, loops, ms per frame per thread, ATE).
std::string FormatSlamSummary(const SlamRunResult& result);

// Fills lost frames and frames before initialisation so every input frame has a pose: a
// frame without one takes the previous frame's (the first tracked one for leading frames).
Trajectory CompleteTrajectory(const std::vector<double>& stamps, const Trajectory& tracked);

}  // namespace vitrine::slam
