#pragma once
// Lists of depth frames (TUM RGB-D style folders) with their colour images and poses.
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/core/trajectory_io.h"

namespace vitrine::cloud {

struct RgbdFrame {
  fs::path depth;                 // depth image (TUM 16-bit PNG, PFM metres, ...)
  fs::path color;                 // empty when there is no colour image
  double timestamp = 0;           // from the file name (TUM: seconds), else the frame's index
  std::optional<Eigen::Isometry3d> world_from_camera;
};

struct RgbdFrameOptions {
  // Colour frames are matched to depth frames by nearest timestamp within this gap (s).
  double max_color_gap = 0.05;
  // Poses are interpolated between trajectory samples; outside the trajectory the
  // nearest pose is used when it is at most this far in time (s), else the frame is dropped.
  double max_pose_gap = 0.1;
  void Check() const;
};

// Frames from `depth_dir` (PNG/PFM/EXR/TIFF files, in natural order). `color_dir` (optional)
// holds colour images matched by timestamp (or by index when names are not numbers).
// `trajectory` (optional) gives each frame a pose. Throws InputError for empty folders.
std::vector<RgbdFrame> ListRgbdFrames(const fs::path& depth_dir, const fs::path& color_dir = {},
                                      const Trajectory* trajectory = nullptr, const RgbdFrameOptions& options = {});

// Pose at time t (core/trajectory_io.h).
using vitrine::PoseAt;

// Reads a depth frame as CV_32F metres (TUM PNG: value / depth_png_scale; PFM: metres).
cv::Mat ReadDepthFrame(const fs::path& path, double depth_png_scale = 5000.0);

}  // namespace vitrine::cloud
