#pragma once
// Disparity -> depth -> coloured 3D points.
//
// Units: depth has the unit of the baseline (metres when the calibration's T is in
// metres). Pixel (u, v) is the pixel centre at integer coordinates (OpenCV convention).
#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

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

// A depth frame prepared for back-projection row by row (inputs checked and converted
// once): for callers that consume the points as they are made, in parallel over rows,
// instead of storing the frame's cloud first (the local/global maps). Same points, in
// the same order, as DepthToCloud. Sampled row r is image row r * stride.
class DepthBackprojector {
 public:
  // Throws as DepthToCloud does. The images must outlive the object.
  // (DepthToCloud is this, row by row, with the kept columns compacted.)
  DepthBackprojector(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                     const BackprojectOptions& options, const cv::Mat& mask, const Eigen::Isometry3d& world_from_camera);

  int rows() const { return rows_; }
  bool with_color() const { return !color_.empty(); }
  const cv::Mat& depth() const { return depth_; }  // CV_32F
  // Sampled row r: every sampled column's world point and colour (0 without a colour
  // image) in separate arrays (vectorised), and keep[i] = 1 where the pixel is kept
  // (depth in range, not masked); other columns hold unspecified values.
  struct Row {
    std::vector<float> x, y, z, red, green, blue;
    std::vector<std::uint8_t> keep;
  };
  int columns() const { return (depth_.cols + stride_ - 1) / stride_; }
  void RowToWorld(int r, Row& out) const;
  // Just the kept columns of sampled row r (keep[i] as above).
  void KeepRow(int r, std::vector<std::uint8_t>& keep) const;

 private:
  cv::Mat depth_, color_, mask_;
  Eigen::Matrix3f R_;
  Eigen::Vector3f t_;
  float inv_fx_, inv_fy_, cx_, cy_, zmin_, zmax_;
  int stride_, rows_;
};

// Rectified-pair path with cv::reprojectImageTo3D semantics: [X Y Z W] = Q [u v d 1],
// P = (X/W, Y/W, Z/W). Invalid disparities (<= 0, non-finite) are skipped; depth
// limits apply to Z. `disparity` is CV_32F (or CV_16S fixed-point x16 from SGBM).
PointCloud DisparityToCloud(const cv::Mat& disparity, const cv::Mat& color, const cv::Mat& Q,
                            const BackprojectOptions& options = {}, const cv::Mat& mask = {});

}  // namespace vitrine::cloud
