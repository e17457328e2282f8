#pragma once
// The SLAM system: tracking on the caller's thread, local mapping and dense mapping on
// their own threads (or, in deterministic mode, all on the caller's thread in a fixed order:
// the same input gives the same trajectory every run).
//
// Threads own their state and exchange immutable messages: keyframes go tracker -> local
// mapper through a bounded queue (the tracker waits when it is full); the local mapper
// answers with the newest LocalMapSnapshot through a one-slot mailbox (newer replaces older)
// and passes keyframes with their refined poses to the dense mapper through another
// bounded queue.
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <vector>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/slam/dense_mapper.h"
#include "vitrine/slam/local_mapper.h"
#include "vitrine/slam/sequence.h"
#include "vitrine/slam/tracker.h"

namespace vitrine::slam {

struct SlamOptions {
  TrackerOptions tracker;
  LocalMapperOptions mapper;
  DenseMapperOptions dense;
  bool dense_enabled = true;
  bool deterministic = false;  // one thread, fixed order
  int keyframe_queue = 4;      // bounded queue lengths
  int dense_queue = 8;
  // Threads: the tracker waits for the mapper's answer to its newest keyframe when the last
  // frame held fewer map inliers than this (or was lost).
  int wait_for_map_below = 100;
  void Check() const;
};

struct FrameRecord {
  int frame_index = 0;
  double timestamp = 0;
  TrackState state = TrackState::kNotInitialised;
  int reference_keyframe = -1;
  Eigen::Isometry3d camera_from_reference = Eigen::Isometry3d::Identity();  // camera_from_world * world_from_keyframe
  bool keyframe = false, relocalised = false;
  int features = 0, with_depth = 0, inliers = 0;
  double track_seconds = 0;
};

struct SlamSummary {
  int frames = 0, tracked = 0, lost = 0, relocalisations = 0, keyframes = 0, map_points = 0, loops = 0;
  double track_ms_median = 0, track_ms_mean = 0, track_ms_max = 0;  // per frame, tracking thread
  double mapper_ms_per_keyframe = 0, ba_ms_per_keyframe = 0;
  double dense_ms_per_keyframe = 0;
  int dense_keyframes = 0;
  std::size_t dense_local_voxels = 0, dense_global_voxels = 0, dense_memory_bytes = 0;
  double wall_seconds = 0;
};

class SlamSystem {
 public:
  SlamSystem(const SequenceInfo& info, const SlamOptions& options);
  // Continues a reloaded map: frames are first relocalised in it (not a new map).
  SlamSystem(const SequenceInfo& info, const SlamOptions& options, Map prior_map);
  ~SlamSystem();  // stops the threads
  SlamSystem(const SlamSystem&) = delete;
  SlamSystem& operator=(const SlamSystem&) = delete;

  const FrameRecord& AddFrame(const InputFrame& frame);
  // Waits for the mapping threads to drain, then stops them. Idempotent.
  void Finish();

  // After Finish: world_from_camera of every frame that was tracked (lost frames keep the
  // last pose before the loss; frames before initialisation are left out), and of the keyframes.
  Trajectory FrameTrajectory() const;
  Trajectory KeyframeTrajectory() const;
  // The dense maps (after Finish).
  cloud::PointCloud DenseGlobalCloud() const;
  cloud::PointCloud DenseLocalCloud() const;
  // Re-fuses every keyframe with its final pose into fresh maps (the dense map after the
  // sparse map's corrections). After Finish.
  cloud::PointCloud RefusedDenseCloud(bool local_resolution) const;
  // Every keyframe (in id order) with its final pose and its depth / colour / mask in the
  // dense camera (undistorted or rectified): for meshing. After Finish.
  using KeyframeDepthFn = std::function<void(const Eigen::Isometry3d& world_from_camera, const cv::Mat& depth,
                                             const cv::Mat& color, const cv::Mat& mask)>;
  void ForEachKeyframeDepth(const KeyframeDepthFn& fn) const;
  const PinholeCamera& dense_camera() const;
  const std::vector<FrameRecord>& frames() const;
  const Map& map() const;  // after Finish
  SlamSummary Summary() const;
  const MapperStats& mapper_stats() const;  // after Finish

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine::slam
