#pragma once
// Multi-view geometry shared by SLAM and digitisation: absolute pose (PnP-RANSAC),
// triangulation and relative pose from the essential matrix. Thin, checked layers over
// OpenCV's calib3d with known-answer tests; all pixels are undistorted (pinhole).
//
// Pose convention: `camera_from_world` (x_cam = R x_world + t), OpenCV camera axes.
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <vector>

#include "vitrine/core/camera.h"

namespace vitrine::slam {

struct PnpOptions {
  double max_reprojection_px = 3.0;  // RANSAC inlier threshold
  int iterations = 100;
  double confidence = 0.99;
  int min_inliers = 12;              // fewer: no pose
  std::uint64_t seed = 1;            // RANSAC sampling (reproducible)
  void Check() const;
};
// Reproducibility: OpenCV's RANSAC draws its samples from a fixed internal seed, so `seed`
// takes effect by visiting the correspondences in a seeded order (cv::theRNG() is also set
// from it for the call and restored afterwards). Same input + same seed: the same result.

struct PnpResult {
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  std::vector<int> inliers;  // indices into the input
};

// World points and their pixels (same count); nullopt when fewer than min_inliers agree.
// RANSAC with AP3P minimal sets (EPnP re-fit on its inliers), then Levenberg-Marquardt
// (cv::solvePnPRefineLM) on the inliers re-classified at max_reprojection_px until stable.
// `inliers` ascending. Throws std::invalid_argument for different counts.
std::optional<PnpResult> SolvePnpRansac(const std::vector<Eigen::Vector3d>& world_points,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const PinholeCamera& camera, const PnpOptions& options = {});

// Linear (DLT) triangulation of one point seen by several cameras, refined by a few
// Gauss-Newton steps on the reprojection error. nullopt when fewer than two views, the
// rays are nearly parallel (parallax below min_parallax_deg) or the point is behind a camera.
// Parallax: the widest angle between two of the viewing rays. Throws std::invalid_argument
// for different counts or a negative min_parallax_deg.
std::optional<Eigen::Vector3d> TriangulatePoint(const std::vector<Eigen::Isometry3d>& camera_from_world,
                                                const std::vector<Eigen::Vector2d>& pixels,
                                                const PinholeCamera& camera, double min_parallax_deg = 1.0);

struct RelativePoseOptions {
  double max_epipolar_px = 1.5;
  double confidence = 0.999;
  int min_inliers = 30;
  std::uint64_t seed = 1;           // as PnpOptions::seed
  double min_parallax_deg = 1.0;    // median ray angle of the inliers below this: nullopt
  void Check() const;
};
struct RelativePose {
  Eigen::Isometry3d second_from_first = Eigen::Isometry3d::Identity();  // translation of unit length
  std::vector<int> inliers;
};
// Essential matrix (5-point RANSAC) + cheirality: the pose of the second view w.r.t. the
// first, up to scale. nullopt with too few inliers or without enough parallax. `inliers`
// (ascending) pass the epipolar test and cheirality, within 50 baselines (cv::recoverPose).
std::optional<RelativePose> EstimateRelativePose(const std::vector<Eigen::Vector2d>& first,
                                                 const std::vector<Eigen::Vector2d>& second,
                                                 const PinholeCamera& camera, const RelativePoseOptions& options = {});

// Undistorts pixels of a camera with OpenCV distortion k1 k2 p1 p2 [k3 [k4 k5 k6 ...]]
// (4, 5, 8, 12 or 14 coefficients, else std::invalid_argument; empty: copies).
std::vector<Eigen::Vector2d> UndistortPixels(const std::vector<Eigen::Vector2d>& pixels, const PinholeCamera& camera,
                                             const std::vector<double>& distortion);

}  // namespace vitrine::slam
