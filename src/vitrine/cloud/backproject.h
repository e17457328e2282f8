#pragma once
// Disparity -> depth -> coloured 3D points.
//
// Units: depth has the unit of the baseline (metres when the calibration's T is in
// metres). Pixel (u, v) is the pixel centre at integer coordinates (OpenCV convention).
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud {

struct BackprojectOptions {
  double min_depth = 0.05;  // points nearer than this are dropped (depth units)
  double max_depth = 20.0;  // points farther than this are dropped
  int stride = 1;           // use every stride-th pixel in u and v
  bool colors = true;       // take colours from the image when one is given
  void Check() const;
};

// z = focal * baseline / d for every pixel; d <= 0, NaN or inf gives 0 (no depth).
// `baseline` may be given signed (T_x < 0): its magnitude is used. Returns CV_32F.
cv::Mat DisparityToDepth(const cv::Mat& disparity, double focal_px, double baseline);

// Back-projects a depth map (CV_32F, 0 or non-finite = no depth; CV_16U is read as
// millimetres) with x = (u - cx) z / fx, y = (v - cy) z / fy. `color` (optional)
// is 8-bit BGR (OpenCV order) or grey of the same size; `mask` (optional, 8-bit,
// same size) keeps only pixels where mask != 0. Points are transformed by
// `world_from_camera`. Throws InputError for mismatched sizes or types.
PointCloud DepthToCloud(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                        const BackprojectOptions& options = {}, const cv::Mat& mask = {},
                        const Eigen::Isometry3d& world_from_camera = Eigen::Isometry3d::Identity());

// As DepthToCloud, into `out` (cleared first; its capacity is reused, so a caller
// that back-projects frame after frame allocates nothing).
void DepthToCloudInto(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                      const BackprojectOptions& options, const cv::Mat& mask,
                      const Eigen::Isometry3d& world_from_camera, PointCloud& out);

// Rectified-pair path with cv::reprojectImageTo3D semantics: [X Y Z W] = Q [u v d 1],
// P = (X/W, Y/W, Z/W). Invalid disparities (<= 0, non-finite) are skipped; depth
// limits apply to Z. `disparity` is CV_32F (or CV_16S fixed-point x16 from SGBM).
PointCloud DisparityToCloud(const cv::Mat& disparity, const cv::Mat& color, const cv::Mat& Q,
                            const BackprojectOptions& options = {}, const cv::Mat& mask = {});

}  // namespace vitrine::cloud
