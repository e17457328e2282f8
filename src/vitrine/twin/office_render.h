#pragma once
// A fixed camera over the simulated office (office_world.h): renders each moment of
// the world with the synth ray caster and reports the exact box of every visible
// item (from the renderer's object-id map), so the twin loop can run on pixels with
// either a real detector or these ground-truth boxes.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/twin/office_world.h"

namespace vitrine::twin {

struct OfficeCameraOptions {
  int width = 640, height = 480;
  double focal = 0;      // pixels; 0 = 0.55 width (about 85 degrees across)
  int supersample = 2;   // K x K samples per pixel (anti-aliasing)
  double noise_sigma = 2;  // sensor noise, 8-bit units
  int threads = 0;       // 0 = all cores (the image does not depend on it)
  int min_visible_pixels = 60;  // smaller visible parts get no box
  void Check() const;
};

struct TruthBox {
  int item_id = 0;
  std::string object_class;
  cv::Rect2f box;  // tight box of the visible pixels
  int pixels = 0;  // visible pixels
};

struct OfficeFrame {
  cv::Mat image;  // BGR
  std::vector<TruthBox> boxes;
};

class OfficeRenderer {
 public:
  // The camera looks over the room from behind its open -Y side, 3.2 m high.
  OfficeRenderer(const Eigen::Vector2d& room_size, const OfficeCameraOptions& options = {});

  OfficeFrame Render(const std::vector<WorldItem>& items, std::uint64_t noise_seed = 0) const;
  // Camera w.r.t. the floor (plane frame = world frame: floor at Z = 0, Z up).
  const pose::PlaneCamera& floor_camera() const { return floor_camera_; }

 private:
  Eigen::Vector2d room_;
  OfficeCameraOptions options_;
  pose::PlaneCamera floor_camera_;
};

}  // namespace vitrine::twin
