#pragma once
// The tracking thread's work: features of each frame, pose from the motion model and the
// previous frame's points, refined against the local map snapshot, the keyframe decision,
// and relocalisation against the local keyframes when tracking is lost.
//
// The tracker owns its state (last frame, velocity, current snapshot); it reads the map
// only through the immutable LocalMapSnapshot the local mapper publishes, and hands new
// keyframes to it as KeyframeMessage.
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "vitrine/slam/features.h"
#include "vitrine/slam/map.h"
#include "vitrine/slam/matching.h"
#include "vitrine/slam/sequence.h"

namespace vitrine::slam {

struct TrackerOptions {
  FeatureOptions features;
  double rgbd_virtual_baseline = 0.08;  // metres (RGB-D: right_u = u - fx * b / z)
  double close_depth_baselines = 40;    // depths under this many baselines are "close" (reliable)
  double max_rgbd_depth = 6.0;          // metres; farther RGB-D depth is ignored
  double rgbd_depth_noise_scale = 3.0;  // times the Kinect depth-noise model in the disparity residual
  int min_tracked_inliers = 30;         // local-map inliers for the frame to count as tracked
  int max_frames_between_keyframes = 0;  // 0: the frame rate (one keyframe a second at least)
  double keyframe_reference_ratio = 0.75;
  std::uint64_t seed = 1;
  void Check() const;
};

enum class TrackState { kNotInitialised, kOk, kLost };
std::string ToString(TrackState state);

struct TrackResult {
  int frame_index = 0;
  double timestamp = 0;
  TrackState state = TrackState::kNotInitialised;
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  int features = 0, with_depth = 0, matches = 0, inliers = 0;
  bool keyframe = false, relocalised = false;
  int reference_keyframe = -1;  // the keyframe the pose is kept relative to
  double seconds = 0;           // tracking time of this frame (wall)
};

class Tracker {
 public:
  Tracker(const SequenceInfo& info, const TrackerOptions& options);
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  // Tracks one frame. When it becomes a keyframe, *keyframe receives the message for the
  // local mapper (its id is assigned here: the tracker is the only creator of keyframes).
  TrackResult Track(const InputFrame& frame, std::optional<KeyframeMessage>* keyframe);
  // The newest local map from the mapper.
  void SetLocalMap(std::shared_ptr<const LocalMapSnapshot> snapshot);
  // Starts in a known map (reloaded): no new map is initialised; every frame is relocalised
  // against the map's keyframes until one fits. Keyframe ids continue from `next_keyframe_id`.
  void StartInMap(std::shared_ptr<const LocalMapSnapshot> whole_map, int next_keyframe_id);
  // True while the tracker waits for the snapshot holding its newest keyframe.
  bool WaitingForMap() const;
  const ScalePyramid& pyramid() const;
  const ObservationModel& observation_model() const;
  double close_depth() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine::slam
