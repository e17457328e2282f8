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
#include "vitrine/cloud/simd4.h"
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
  int columns() const { return (depth_.cols + stride_ - 1) / stride_; }
  // Calls fn(i, point, colour) for every kept column i of sampled row r (depth in range,
  // not masked), in order: point = (x, y, z, 1) in the world frame, colour = (r, g, b, 0),
  // 0 without a colour image. Inline, so that per-pixel consumers compile into one loop.
  template <typename Fn>
  void ForEachKept(int r, Fn&& fn) const;
  // Just the kept columns of sampled row r (keep[i] = 1 where column i is kept).
  void KeepRow(int r, std::vector<std::uint8_t>& keep) const;

 private:
  cv::Mat depth_, color_, mask_;
  Eigen::Matrix3f R_;
  Eigen::Vector3f t_;
  // Whether depth z is kept: in [zlo, zmax] with zlo > 0 (two comparisons, false for NaN).
  // Static, with the bounds passed in: the callers' byte stores would otherwise make the
  // compiler reload members in their loops.
  static bool KeepsDepth(float z, float zlo, float zmax) { return (z >= zlo) & (z <= zmax); }

  float inv_fx_, inv_fy_, cx_, cy_, zlo_, zmax_;
  int stride_, rows_;
};

template <typename Fn>
void DepthBackprojector::ForEachKept(int r, Fn&& fn) const {
  using simd::F4;
  const int n = columns(), v = r * stride_, step = stride_;
  const float* z_row = depth_.ptr<float>(v);
  const std::uint8_t* m_row = mask_.empty() ? nullptr : mask_.ptr<std::uint8_t>(v);
  const std::uint8_t* c_row = color_.empty() ? nullptr : color_.ptr<std::uint8_t>(v);
  const int channels = color_.empty() ? 0 : color_.channels();
  // Column i at depth z is the world point z * (ray0 + i * ray_step) + origin.
  const Eigen::Vector3f r0 = R_ * Eigen::Vector3f(-cx_ * inv_fx_, (static_cast<float>(v) - cy_) * inv_fy_, 1.0f);
  const Eigen::Vector3f rs = R_.col(0) * (static_cast<float>(step) * inv_fx_);
  const F4 ray0 = {r0.x(), r0.y(), r0.z(), 0.0f}, ray_step = {rs.x(), rs.y(), rs.z(), 0.0f};
  const F4 origin = {t_.x(), t_.y(), t_.z(), 1.0f};
  const float zlo = zlo_, zmax = zmax_;
  // The last pixel of a row is read byte by byte (a 4-byte read could pass the image's end).
  const int whole_reads = channels == 4 ? n : n - 1;
  for (int i = 0; i < n; ++i) {
    const float z = z_row[i * step];
    if (!KeepsDepth(z, zlo, zmax)) continue;
    if (m_row && !m_row[i * step]) continue;
    const F4 p = (ray0 + static_cast<float>(i) * ray_step) * z + origin;
    F4 c = {0.0f, 0.0f, 0.0f, 0.0f};
    if (channels == 1) {
      const float g = c_row[i * step];
      c = F4{g, g, g, 0.0f};
    } else if (channels > 1) {  // BGR or BGRA
      const std::uint8_t* px = c_row + static_cast<std::ptrdiff_t>(i) * step * channels;
      c = i < whole_reads ? simd::BgrxToRgb0(px)
                          : F4{static_cast<float>(px[2]), static_cast<float>(px[1]), static_cast<float>(px[0]), 0.0f};
    }
    fn(i, p, c);
  }
}

// Rectified-pair path with cv::reprojectImageTo3D semantics: [X Y Z W] = Q [u v d 1],
// P = (X/W, Y/W, Z/W). Invalid disparities (<= 0, non-finite) are skipped; depth
// limits apply to Z. `disparity` is CV_32F (or CV_16S fixed-point x16 from SGBM).
PointCloud DisparityToCloud(const cv::Mat& disparity, const cv::Mat& color, const cv::Mat& Q,
                            const BackprojectOptions& options = {}, const cv::Mat& mask = {});

}  // namespace vitrine::cloud
