#pragma once
// Bundle adjustment and pose-graph optimisation on Ceres, pose-only optimisation as a
// 6x6 Levenberg-Marquardt in Eigen (the tracking hot path: ~0.5 ms for 1000 observations),
// with robust (Huber) losses and ORB-SLAM-style outlier rounds. Ceres stays inside the .cc.
//
// Observations are undistorted pixels (u, v) and, for stereo or RGB-D measurements, the
// virtual right-image column u_right = u - fx * baseline / z (RGB-D: a virtual baseline),
// as in ORB-SLAM; each is weighted by 1 / sigma2 (the keypoint's pyramid-level variance).
// Poses are camera_from_world.
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <vector>

#include "vitrine/core/camera.h"

namespace vitrine::slam {

// chi2 at 95 % for 2 (mono) and 3 (stereo) degrees of freedom: the outlier thresholds
// on the whitened squared reprojection error.
inline constexpr double kChi2Mono95 = 5.991;
inline constexpr double kChi2Stereo95 = 7.815;

struct Observation {
  int pose = 0;    // index into the poses
  int point = 0;   // index into the points
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double right_u = std::numeric_limits<double>::quiet_NaN();  // NaN: monocular observation
  double sigma2 = 1;                                          // pixel variance (>= 1 per pyramid level)
  // RGB-D: > 0 makes the third residual the measured disparity u - right_u = fx b / z against
  // the projected one, with this standard deviation (pixels; from the depth sensor's noise),
  // independent of the pixel's own error. 0: stereo, the right column with sigma2.
  double disparity_sigma = 0;
};

struct BundleOptions {
  double huber_mono = 2.4477;    // sqrt(chi2 95 %, 2 dof) in sigmas
  double huber_stereo = 2.7955;  // sqrt(chi2 95 %, 3 dof)
  int max_iterations = 10;       // per solve (per round)
  int outlier_rounds = 2;        // solve, drop chi2 outliers, solve again (>= 1 solves)
  int threads = 1;               // Ceres threads (1: deterministic)
  void Check() const;
};

struct BundleProblem {
  PinholeCamera camera;
  double baseline = 0;                           // for right_u (metres; > 0 when any right_u is given)
  std::vector<Eigen::Isometry3d> poses;          // camera_from_world, optimised in place
  std::vector<bool> pose_fixed;                  // same size as poses
  std::vector<Eigen::Vector3d> points;           // world, optimised in place
  std::vector<bool> point_fixed;                 // same size as points (empty: none fixed)
  std::vector<Observation> observations;
};

// Each round solves over the current inliers, then re-classifies every observation by its
// whitened chi2 (> kChi2Mono95 / kChi2Stereo95, or not in front of its camera: outlier; an
// earlier outlier that fits again comes back). Observations behind their camera at the
// start never enter. Fixed poses and points keep their exact values.
struct BundleReport {
  // rms of the whitened residual components (sigmas) over the final inliers, at the
  // initial and at the final state.
  double initial_rms_px = 0, final_rms_px = 0;
  std::vector<bool> inlier;                     // per observation, after the last round
  int inliers = 0;
  int iterations = 0;
  bool converged = false;
};

// Throws std::invalid_argument for inconsistent sizes or indices, sigma2 <= 0, or right_u
// without a positive baseline; OptionsError for bad options.
BundleReport SolveBundle(BundleProblem& problem, const BundleOptions& options = {});

// Motion-only: optimises `camera_from_world` against fixed world points, 4 rounds of at most
// options.max_iterations steps with outlier rejection at chi2 95 % and the Huber kernel
// dropped in the last round (ORB-SLAM's Optimizer::PoseOptimization); stops early once the
// inlier set no longer changes. Uses huber_mono / huber_stereo / max_iterations of the
// options. `observations` use pose 0 and index `points` (else std::invalid_argument).
// Returns the per-observation inlier flags; with fewer than 6 residuals the pose is kept.
struct PoseOnlyReport {
  std::vector<bool> inlier;
  int inliers = 0;
  double final_rms = 0;  // in sigmas over the inliers
};
PoseOnlyReport OptimisePose(Eigen::Isometry3d& camera_from_world, const std::vector<Eigen::Vector3d>& points,
                            const std::vector<Observation>& observations, const PinholeCamera& camera,
                            double baseline, const BundleOptions& options = {});

// Pose graph on SE(3): nodes are world_from_camera poses, edges relative measurements
// `to_from_from`-style: measured = inverse(world_from_camera[a]) * world_from_camera[b]
// (b in a's frame), weighted by `information` (6x6, translation then rotation).
struct PoseGraphEdge {
  int a = 0, b = 0;
  Eigen::Isometry3d a_from_b = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
};
struct PoseGraphOptions {
  int max_iterations = 50;
  double huber = 0;  // 0: plain least squares
  void Check() const;
};
// `fixed`: empty or one flag per pose; with none fixed the first node that has an edge
// (node 0) is held. Nodes without edges are left as they are. Throws std::invalid_argument
// for edge indices out of range or equal, or an information matrix that is not positive
// definite.
struct PoseGraphReport {
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;
};
PoseGraphReport OptimisePoseGraph(std::vector<Eigen::Isometry3d>& world_from_camera, const std::vector<bool>& fixed,
                                  const std::vector<PoseGraphEdge>& edges, const PoseGraphOptions& options = {});

}  // namespace vitrine::slam
