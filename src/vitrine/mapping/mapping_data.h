#pragma once
// Correspondence sources: a synthetic camera over a floor, and real RGB-D frames
// (TUM format: depth + ground-truth pose -> points on the dominant horizontal plane).
#include <Eigen/Geometry>

#include "vitrine/core/camera.h"
#include "vitrine/mapping/correspondence.h"

namespace vitrine::mapping {

struct SyntheticFloorOptions {
  int width = 640, height = 480;
  double fx = 600, fy = 600;   // principal point at the image centre
  double camera_height = 2.6;  // m above the floor
  double pitch_deg = 35;       // optical axis below the horizontal
  double roll_deg = 2;         // small mounting roll
  double max_range = 8;        // floor points farther than this (m) are not used
  int num_points = 800;
  double noise_px = 1.5;          // Gaussian noise (sigma) on the detected bottom centre
  double outlier_fraction = 0;    // gross detector errors ...
  double outlier_px = 40;         // ... uniform in +-outlier_px
  unsigned seed = 1;
  void Check() const;
};

struct SyntheticFloor {
  Correspondences data;       // noisy (u, v) -> true (X, Y)
  Correspondences noiseless;  // same floor points, exact pixels
  PinholeCamera camera;
  Eigen::Isometry3d floor_from_camera = Eigen::Isometry3d::Identity();  // floor frame: Z up, floor is Z = 0
};

// A camera mounted camera_height above the floor, looking along +Y tilted down;
// floor points are drawn uniformly over the visible pixels (up to max_range).
SyntheticFloor GenerateSyntheticFloor(const SyntheticFloorOptions& options);

struct RgbdPlaneOptions {
  int frame = -1;               // index into rgb.txt; -1: first frame with ground truth and depth on disk
  int max_points = 1500;        // sub-sampled plane pixels
  double max_depth = 4.5;       // m
  double ransac_threshold = 0.015;  // m, point-to-plane
  int ransac_iterations = 400;
  double max_tilt_deg = 20;     // plane normal vs the world's vertical axis (Z)
  unsigned seed = 1;
  void Check() const;
};

struct RgbdPlaneResult {
  Correspondences data;
  std::string rgb_file, depth_file;
  double timestamp = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // world frame
  double height = 0;          // plane's world Z at its centroid (m)
  int inliers = 0, valid_pixels = 0;
  double rms_distance = 0;    // inliers' point-to-plane RMS (m)
};

// Reads a TUM RGB-D folder (meta.json with "calibration": fx fy cx cy depth_scale,
// rgb.txt, depth.txt, groundtruth.txt): the frame's depth pixels go to world
// coordinates with the interpolated ground-truth pose, RANSAC finds the largest
// near-horizontal plane, and each inlier pixel (u, v) gets its position (X, Y)
// in a plane frame (origin at the inliers' centroid, X = world X projected).
RgbdPlaneResult ExtractRgbdPlaneCorrespondences(const fs::path& dataset_dir, const RgbdPlaneOptions& options);

}  // namespace vitrine::mapping
