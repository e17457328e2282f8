#pragma once
// Rendering synth::Scene into images with exact ground truth.
//
//   synth::Scene scene = synth::MakeScene({});                  // gallery, rich texture, seed 1
//   synth::StereoScene s = synth::RenderStereoPair(scene, {}, {}); // 640x480 rectified pair + GT
//   synth::WriteStereoSceneFolder("out/gallery", s, {});          // see synth_io.h
//
// Pixel (u, v) has its centre at (u, v) (OpenCV convention); GT (depth, disparity,
// masks) is exact for the ray through the pixel centre. Colours are 8-bit BGR.
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>

#include "vitrine/core/camera.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/synth/scene.h"

namespace vitrine::synth {

// Most pixels per rendered view: `synth stereo` needs about 140 bytes a pixel (measured at
// 1024 x 1024: 149 MB), so 16 Mpixel is some 2.3 GB.
constexpr std::int64_t kMaxSynthPixels = std::int64_t{16} << 20;
// Most colour samples per view (pixels x supersample^2): 1920 x 1080 at --supersample 8; at
// some 10 us a sample (one busy core) that is minutes, not hours.
constexpr std::int64_t kMaxSynthSamples = std::int64_t{128} << 20;

struct RenderOptions {
  int supersample = 1;          // K x K colour samples per pixel (anti-aliasing); GT stays from the centre ray
  int threads = 0;              // <= 0: all cores; the result does not depend on it
  bool shadows = true;          // cast shadows from lights that have `shadows` set
  double light_scale = 1.0;     // multiplies every light (per-frame lighting changes)
  double exposure = 1.0;        // linear gain before the gamma curve
  double bias = 0.0;            // added after the gamma curve, in 8-bit units
  double noise_sigma = 0.0;     // Gaussian sensor noise (8-bit units), seeded per pixel
  std::uint64_t noise_seed = 0;
  void Check() const;  // throws OptionsError listing every problem
};

struct RenderedView {
  cv::Mat color;      // CV_8UC3 BGR
  cv::Mat depth;      // CV_32F metres along the optical axis (z), +inf where the ray hits nothing
  cv::Mat object_id;  // CV_32S Primitive::object_id of the visible surface, -1 where nothing is hit
};

// Renders one pinhole view; world_from_camera uses OpenCV camera axes.
RenderedView RenderView(const Scene& scene, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera,
                        const RenderOptions& options);

struct StereoRigSpec {
  int width = 640;
  int height = 480;
  double focal = 0;        // pixels; 0: max(0.58 width, 1.1 height) (KITTI-like for wide images)
  double baseline = 0.12;  // metres (ignored when max_disp > 0)
  int max_disp = 0;        // > 0: the baseline is chosen so every GT disparity is < max_disp (largest ~0.95 max_disp)
  double right_gain = 1.0;  // right camera exposure relative to the left (illumination-change tests)
  double right_bias = 0.0;  // right camera offset in 8-bit units
  std::optional<Eigen::Isometry3d> world_from_left;  // default: Scene::stereo_view
  void Check() const;
  double Focal() const { return focal > 0 ? focal : std::max(0.58 * width, 1.1 * height); }
};

// A rectified pair: the right camera is the left one moved by `baseline` along its x axis.
struct StereoScene {
  cv::Mat left, right;                      // CV_8UC3 BGR
  cv::Mat disparity_left, disparity_right;  // CV_32F pixels (f b / z), +inf where no GT; left (x,y) <-> right (x-d, y)
  cv::Mat nonocc;                           // CV_8U: 255 where the left pixel's 3D point is seen by the right camera
  cv::Mat depth_left, depth_right;          // CV_32F metres (z), +inf where no GT
  cv::Mat object_id_left;                   // CV_32S
  PinholeCamera camera;                     // both views
  double baseline = 0;
  int max_disp = 0;  // exclusive bound on GT disparity (search range for matchers)
  Eigen::Isometry3d world_from_left = Eigen::Isometry3d::Identity();

  StereoCalibration Calibration() const;  // StereoCalibration::Ideal for this rig
};

StereoScene RenderStereoPair(const Scene& scene, const StereoRigSpec& rig, const RenderOptions& options);

}  // namespace vitrine::synth
