#pragma once
// Keypoints of one frame for SLAM: ORB on an image pyramid, spread over a grid of cells
// (FAST with a lower threshold where a cell has none), undistorted, with depth from the
// RGB-D image or from matching the rectified right image along rows, and a grid index for
// search by area.
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "vitrine/core/camera.h"

namespace vitrine::slam {

struct FeatureOptions {
  int features = 1000;        // per image
  double scale_factor = 1.2;
  int levels = 8;
  int fast_threshold = 20;    // FAST threshold; cells without corners retry with min_fast_threshold
  int min_fast_threshold = 7;
  int cell_size = 32;         // pixels (level 0) of the distribution grid
  bool subpixel = true;       // refine corners to a fraction of a pixel (cv::cornerSubPix)
  void Check() const;
};

struct FrameFeatures {
  std::vector<cv::KeyPoint> keypoints;   // raw (distorted) image coordinates, octave = pyramid level
  std::vector<Eigen::Vector2d> pixels;   // undistorted pixels
  cv::Mat descriptors;                   // N x 32, CV_8U
  std::vector<float> depth;              // metres along z; <= 0: none
  std::vector<float> right_u;            // virtual right column u - bf / z; NaN: none
  int width = 0, height = 0;             // image size (undistorted bounds are [min_u, max_u] x [min_v, max_v])
  double min_u = 0, max_u = 0, min_v = 0, max_v = 0;

  std::size_t size() const { return keypoints.size(); }
  // Indices of keypoints (undistorted) within `radius` of (u, v) at levels [min_level, max_level]
  // (-1: any). Needs BuildGrid.
  std::vector<int> InArea(double u, double v, double radius, int min_level = -1, int max_level = -1) const;
  void BuildGrid();

 private:
  static constexpr int kGridCols = 64, kGridRows = 48;
  std::vector<std::vector<int>> grid_;
  double cell_w_ = 1, cell_h_ = 1;
};

// Pyramid scale information shared by every frame of a run.
struct ScalePyramid {
  std::vector<double> scale, sigma2, inv_sigma2;
  explicit ScalePyramid(const FeatureOptions& options = {});
};

class OrbExtractor {
 public:
  explicit OrbExtractor(const FeatureOptions& options = {});
  ~OrbExtractor();
  OrbExtractor(OrbExtractor&&) noexcept;
  OrbExtractor& operator=(OrbExtractor&&) noexcept;
  // Keypoints and descriptors of a grey image (CV_8U). Deterministic.
  void Extract(const cv::Mat& grey, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors);
  const FeatureOptions& options() const { return options_; }
  const ScalePyramid& pyramid() const { return pyramid_; }

 private:
  struct Impl;
  FeatureOptions options_;
  ScalePyramid pyramid_;
  std::unique_ptr<Impl> impl_;
};

struct StereoDepthOptions {
  double min_depth = 0.1;     // metres
  double max_depth = 0;       // 0: 40 baselines (ORB-SLAM's close/far threshold is separate)
  int sad_window = 5;         // half window of the sub-pixel SAD refinement
  int max_hamming = 75;
};

// RGB-D frame: features of `image` (BGR or grey), depth looked up at each raw keypoint in
// `depth` (CV_32F metres), right_u from the virtual baseline `virtual_baseline` (metres).
FrameFeatures ExtractRgbdFeatures(OrbExtractor& extractor, const cv::Mat& image, const cv::Mat& depth,
                                  const PinholeCamera& camera, const std::vector<double>& distortion,
                                  double virtual_baseline, double max_depth);
// Stereo frame (rectified pair): features of both images, matched along rows.
FrameFeatures ExtractStereoFeatures(OrbExtractor& left_extractor, OrbExtractor& right_extractor, const cv::Mat& left,
                                    const cv::Mat& right, const PinholeCamera& camera, double baseline,
                                    const StereoDepthOptions& options = {});

// Hamming distance of two 32-byte ORB descriptors.
int DescriptorDistance(const unsigned char* a, const unsigned char* b);

}  // namespace vitrine::slam
