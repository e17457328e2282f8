#pragma once
// Disparity accuracy metrics as defined in ../shared/data/stereo/BASELINES.md:
//   bad-t   % of mask pixels with |d - gt| > t px; a pixel without estimate is bad
//   avgerr  mean |d - gt| over mask pixels that have an estimate
//   rms     sqrt(mean (d - gt)^2) over the same pixels
//   D1      KITTI: % of mask pixels with |d - gt| > 3 px and > 5 % of gt; no estimate = bad
//   density % of ALL image pixels with an estimate
// The mask is valid GT (and the scene's non-occlusion mask where it has one).
// An estimate is any finite disparity; +inf / NaN mean "no estimate".
#include <array>
#include <opencv2/core.hpp>
#include <vector>

namespace vitrine::eval {

inline constexpr std::array<double, 4> kBadThresholds = {0.5, 1.0, 2.0, 3.0};

struct StereoMetricsOptions {
  double d1_abs_px = 3.0;     // KITTI D1: error must exceed this ...
  double d1_rel = 0.05;       // ... and this fraction of the GT disparity
  void Check() const;
};

struct StereoMetrics {
  std::array<double, kBadThresholds.size()> bad_pct{};  // per kBadThresholds
  double avg_err_px = 0;
  double rms_px = 0;
  double d1_pct = 0;
  double density_pct = 0;
  long long mask_pixels = 0;        // pixels evaluated
  long long mask_estimated = 0;     // of which with an estimate
  long long image_pixels = 0;
  long long image_estimated = 0;

  double Bad(double threshold) const;  // bad_pct for one of kBadThresholds; throws otherwise
};

// `disparity`, `gt`: CV_32FC1 of one size; `mask`: CV_8UC1 of that size (non-zero =
// evaluate), already restricted to valid GT. Empty mask: every pixel with finite GT.
// Throws Error for wrong types or sizes. With no mask pixel the bad/avg/rms/D1 values are NaN.
StereoMetrics ComputeStereoMetrics(const cv::Mat& disparity, const cv::Mat& gt, const cv::Mat& mask = cv::Mat(),
                                   const StereoMetricsOptions& options = {});

// Arithmetic mean of each metric over scenes (as Middlebury averages), ignoring NaNs;
// counts are summed.
StereoMetrics MeanStereoMetrics(const std::vector<StereoMetrics>& per_scene);

}  // namespace vitrine::eval
