#pragma once
// Feature matching for SLAM: guided search of projected 3D points in a frame's grid, and
// descriptor matching between two frames with a ratio test and an orientation check.
#include <Eigen/Geometry>
#include <utility>
#include <vector>

#include "vitrine/core/camera.h"
#include "vitrine/slam/bundle_adjustment.h"
#include "vitrine/slam/features.h"

namespace vitrine::slam {

inline constexpr int kMatchHigh = 100;  // ORB-SLAM's TH_HIGH
inline constexpr int kMatchLow = 50;    // TH_LOW

struct ProjectedCandidate {
  Eigen::Vector3d world = Eigen::Vector3d::Zero();
  const unsigned char* descriptor = nullptr;
  int level = 0;         // expected pyramid level
  float angle = -1;      // keypoint angle when known (orientation check)
  double view_cos = 1;   // cosine between the viewing ray and the point's mean normal
  int id = -1;           // caller's id
};

struct ProjectionSearchOptions {
  double radius = 3;           // pixels at level 0, times the level's scale
  bool scale_by_view = false;  // ORB-SLAM: 2.5x for frontal views, 4x for oblique
  int level_window = 1;        // accept keypoints within this many levels of the expected one
  double ratio = 1.0;          // best / second best at the same level (1: no test)
  int max_distance = kMatchHigh;
  bool check_orientation = false;
  double baseline = 0;         // > 0: also check the right column where the keypoint has one
};

// (candidate index, keypoint index) pairs; each keypoint used once; keypoints with
// taken[k] set are skipped and matched ones are marked.
std::vector<std::pair<int, int>> SearchByProjection(const std::vector<ProjectedCandidate>& candidates,
                                                    const Eigen::Isometry3d& camera_from_world, const FrameFeatures& frame,
                                                    const PinholeCamera& camera, const ScalePyramid& pyramid,
                                                    const ProjectionSearchOptions& options, std::vector<char>& taken);

// Mutual best descriptor matches a -> b passing the ratio test (and the orientation
// histogram check): (index in a, index in b).
std::vector<std::pair<int, int>> MatchByDescriptor(const FrameFeatures& a, const FrameFeatures& b, double ratio,
                                                   int max_distance, bool check_orientation);

// Pyramid level a point at `distance` is expected at (max_distance: its farthest range).
int PredictLevel(double distance, double max_distance, const ScalePyramid& pyramid);

// Keeps the pairs whose angle difference falls in the three fullest of 30 histogram bins.
void KeepConsistentOrientation(std::vector<std::pair<int, int>>& pairs, const std::vector<float>& angle_difference);

// How a keypoint becomes an optimisation observation: pixel variance from its pyramid level;
// for RGB-D with depth, the disparity residual weighted by the depth sensor's noise
// sigma(z) = noise_scale * (0.0012 + 0.0019 (z - 0.4)^2) m (Kinect-type, Nguyen et al. 2012);
// for stereo, the right column with the pixel variance.
struct ObservationModel {
  const ScalePyramid* pyramid = nullptr;
  bool rgbd = false;
  double bf = 0;                 // fx * (virtual) baseline
  double depth_noise_scale = 1;  // RGB-D: multiplies the sensor model (registration, timing)
  Observation Make(const FrameFeatures& f, int keypoint, int pose, int point) const;
};

}  // namespace vitrine::slam
