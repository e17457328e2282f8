#pragma once
// Test-data generator for yaw estimation: keyboard-, laptop- and monitor-like
// 3-D boxes on a textured table, rendered through a pinhole camera at known
// yaw, with varied lighting, shadows, clutter and sensor noise. Each scene is a
// pure function of (seed, index).
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/pose/yaw_estimator.h"

namespace vitrine::pose {

struct YawSceneOptions {
  int width = 640, height = 480;
  double fx = 600, fy = 600;
  double min_elevation_deg = 35, max_elevation_deg = 65;  // camera's view angle above the table
  double max_relative_yaw_deg = 70;  // object yaw w.r.t. facing the camera
  int max_clutter = 6;               // random papers, mugs, pens on the table
  double noise_sigma = 3;            // grey levels
  double box_jitter = 0.04;          // detector-like noise on each box edge, fraction of the box size
  std::vector<std::string> classes = {"keyboard", "laptop", "monitor"};
  unsigned seed = 1;
  void Check() const;
};

struct YawScene {
  cv::Mat image;             // BGR
  std::string object_class;
  double yaw_deg = 0;        // ground truth in the plane frame, (-180, 180]
  cv::Rect2d true_box;       // tight bounding box of the rendered object
  cv::Rect2d box;            // with detector-like jitter
  PlaneCamera geometry;      // camera w.r.t. the table plane
};

YawScene RenderYawScene(const YawSceneOptions& options, int index);

}  // namespace vitrine::pose
