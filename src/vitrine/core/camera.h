#pragma once
// Pinhole camera model (OpenCV convention: x right, y down, z forward).
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>

namespace vitrine {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;

  Eigen::Vector2d Project(const Eigen::Vector3d& p_cam) const { return {fx * p_cam.x() / p_cam.z() + cx, fy * p_cam.y() / p_cam.z() + cy}; }
  // Point at depth z (along the optical axis) seen at pixel (u, v).
  Eigen::Vector3d Backproject(double u, double v, double z) const { return {(u - cx) * z / fx, (v - cy) * z / fy, z}; }
  cv::Matx33d K() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }
  static PinholeCamera FromK(const cv::Mat& K, cv::Size size);
  // Throws OptionsError naming `what` when focal lengths or size are not positive.
  void Check(const std::string& what = "camera") const;
};

}  // namespace vitrine
