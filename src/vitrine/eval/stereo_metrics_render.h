#pragma once
// Images for looking at stereo results: error map and disparity preview.
#include <opencv2/core.hpp>
#include <string>

namespace vitrine::eval {

struct ErrorMapOptions {
  double bad_threshold_px = 2.0;  // errors above this are drawn in red ("bad")
  std::string title;              // printed in the legend row, e.g. "teddy / sgbm"
  void Check() const;
};

// BGR image: |d - gt| colour-mapped from 0 to the bad threshold (viridis) where the
// estimate is good, red where it is bad, white where a pixel to evaluate has no
// estimate, and the dimmed left image where nothing is evaluated (no GT / masked).
// Below it: the colour bar and a row of swatches with the share of each class.
// `mask`: CV_8UC1 pixels to evaluate (empty: finite GT); `left`: 8-bit grey/BGR or empty.
cv::Mat RenderErrorMap(const cv::Mat& disparity, const cv::Mat& gt, const cv::Mat& mask, const cv::Mat& left,
                       const ErrorMapOptions& options = {});

// Colour-mapped disparity (jet, 0 .. max_disp px, legend); no estimate in black.
cv::Mat RenderDisparityPreview(const cv::Mat& disparity, int max_disp);

}  // namespace vitrine::eval
