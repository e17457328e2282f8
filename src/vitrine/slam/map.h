#pragma once
// The sparse SLAM map (keyframes, map points, covisibility) and the immutable messages
// between the threads: the tracker sends new keyframes to the local mapper, the local
// mapper publishes snapshots of the local map for the tracker. The Map itself is owned by
// the local mapper; nothing else holds a reference to it.
#include <Eigen/Geometry>
#include <array>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <vector>

#include "vitrine/slam/features.h"

namespace vitrine::slam {

// What a keyframe's image gives the dense thread (immutable, shared).
struct KeyframeImages {
  cv::Mat color;  // BGR (or grey)
  cv::Mat depth;  // RGB-D: CV_32F metres; empty for stereo
  cv::Mat right;  // stereo: rectified right image
  cv::Mat mask;   // optional, 0 = ignore
};

// A new keyframe, from the tracker.
struct KeyframeMessage {
  int id = -1;  // assigned by the tracker, increasing
  int frame_index = 0;
  double timestamp = 0;
  std::shared_ptr<const FrameFeatures> features;
  std::shared_ptr<const KeyframeImages> images;
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  std::vector<int> points;  // per keypoint: matched map point id (inlier), -1 none
  // Since the previous keyframe: how often each map point was predicted in view / matched.
  std::vector<std::pair<int, int>> visible, found;  // (point id, count)
};

struct MapPoint {
  int id = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  std::array<unsigned char, 32> descriptor{};
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // mean viewing direction
  double min_distance = 0, max_distance = 0;          // scale invariance range
  std::map<int, int> observations;                     // keyframe id -> keypoint index
  int first_keyframe = -1, reference_keyframe = -1;
  int visible = 1, found = 1;
  bool bad = false;
};

struct Keyframe {
  int id = -1;
  int frame_index = 0;
  double timestamp = 0;
  std::shared_ptr<const FrameFeatures> features;
  std::shared_ptr<const KeyframeImages> images;
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  std::vector<int> points;         // per keypoint: map point id, -1 none
  std::map<int, int> covisibility;  // other keyframe id -> shared points
  Eigen::Vector3d Center() const { return camera_from_world.inverse().translation(); }
};

// A map point as the tracker sees it.
struct TrackPoint {
  int id = -1;
  Eigen::Vector3d position;
  std::array<unsigned char, 32> descriptor{};
  Eigen::Vector3d normal;
  double min_distance = 0, max_distance = 0;
  int observations = 0;
};

// The local map around the newest keyframe, published by the local mapper.
struct LocalMapSnapshot {
  int reference_keyframe = -1;
  Eigen::Isometry3d reference_pose = Eigen::Isometry3d::Identity();  // camera_from_world of it
  std::vector<TrackPoint> points;
  std::unordered_map<int, int> index_of;  // point id -> index in points
  // The reference keyframe's features and point ids (relocalisation against it).
  std::shared_ptr<const FrameFeatures> reference_features;
  std::vector<int> reference_points;
  // Keyframes of the local window (ids, poses, features, point ids) for relocalisation.
  struct KeyframeView {
    int id;
    Eigen::Isometry3d camera_from_world;
    std::shared_ptr<const FrameFeatures> features;
    std::vector<int> points;
  };
  std::vector<KeyframeView> keyframes;
  int map_keyframes = 0, map_points = 0;
};

class Map {
 public:
  std::unordered_map<int, Keyframe>& keyframes() { return keyframes_; }
  const std::unordered_map<int, Keyframe>& keyframes() const { return keyframes_; }
  std::unordered_map<int, MapPoint>& points() { return points_; }
  const std::unordered_map<int, MapPoint>& points() const { return points_; }
  int NewKeyframeId() { return next_keyframe_++; }
  int NewPointId() { return next_point_++; }
  Keyframe* FindKeyframe(int id);
  MapPoint* FindPoint(int id);
  // Adds / removes the observation both ways.
  void AddObservation(int keyframe, int keypoint, int point);
  void EraseObservation(int keyframe, int point);
  // Marks the point bad and removes its observations.
  void ErasePoint(int point);
  // Replaces `from` by `into` in every keyframe observing `from` (keeps into's observation
  // where a keyframe sees both).
  void ReplacePoint(int from, int into);
  // Recomputes the representative descriptor, normal and distance range from its observations.
  void UpdatePoint(int point, const ScalePyramid& pyramid);
  // Recomputes a keyframe's covisibility (and its neighbours' entries for it).
  void UpdateCovisibility(int keyframe);
  // Keyframe ids by covisibility weight, strongest first, at most `count`.
  std::vector<int> BestCovisible(int keyframe, int count, int min_weight = 1) const;

  // Reload: the map as a versioned binary file (atomically written).
  int next_keyframe() const { return next_keyframe_; }
  int next_point() const { return next_point_; }
  void SetNextIds(int keyframe, int point) { next_keyframe_ = keyframe, next_point_ = point; }

 private:
  std::unordered_map<int, Keyframe> keyframes_;
  std::unordered_map<int, MapPoint> points_;
  int next_keyframe_ = 0, next_point_ = 0;
};

}  // namespace vitrine::slam
