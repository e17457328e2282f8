#pragma once
// Images people look at: colour-mapped scalar fields (disparity, depth, error) with a legend.
#include <opencv2/core.hpp>
#include <string>

namespace vitrine {

struct ColormapOptions {
  double min_value = 0;       // value mapped to the first colour
  double max_value = -1;      // value mapped to the last colour; <= min_value: use the data's range
  int colormap = 2;           // cv::COLORMAP_JET
  bool legend = true;         // append a colour bar with tick labels below the image
  std::string unit = "px";    // shown in the legend
  cv::Scalar invalid_color{0, 0, 0};
};

// Maps a CV_32FC1 field to BGR; non-finite pixels get invalid_color.
cv::Mat ColorizeScalarField(const cv::Mat& field, const ColormapOptions& options = {});

}  // namespace vitrine
