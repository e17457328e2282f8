#pragma once
// Splitting the composite frames of single-USB stereo cameras (one image holding both views).
#include <opencv2/core.hpp>
#include <string>

namespace vitrine::calib {

enum class CompositeLayout { kSideBySide, kTopBottom };

struct CompositeOptions {
  CompositeLayout layout = CompositeLayout::kSideBySide;
  int split_at = -1;          // column (side-by-side) or row (top/bottom) where the second view starts; -1 = middle
  bool first_is_left = true;  // false when the camera puts the right view first
  void Check() const;
};

struct StereoFrame {
  cv::Mat left, right;
};

// Splits `frame`; throws InputError naming `source` when the split is impossible
// (split outside the frame, halves of different size when splitting at the middle of an odd width).
StereoFrame SplitComposite(const cv::Mat& frame, const CompositeOptions& options, const std::string& source = "frame");

CompositeLayout ParseCompositeLayout(const std::string& name);  // "sbs"/"side-by-side", "tb"/"top-bottom"

}  // namespace vitrine::calib
