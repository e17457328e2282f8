#include "vitrine/calib/composite.h"

#include <fmt/format.h>

#include "vitrine/core/error.h"

namespace vitrine::calib {

void CompositeOptions::Check() const {
  ProblemList p("composite options");
  p.Require(split_at == -1 || split_at > 0, fmt::format("--split-at must be -1 (the middle) or a positive column/row, got {}", split_at));
  p.ThrowIfAny();
}

StereoFrame SplitComposite(const cv::Mat& frame, const CompositeOptions& options, const std::string& source) {
  options.Check();
  if (frame.empty()) throw InputError(source, "empty composite frame");
  const bool sbs = options.layout == CompositeLayout::kSideBySide;
  const int extent = sbs ? frame.cols : frame.rows;
  int split = options.split_at;
  if (split < 0) {
    if (extent % 2 != 0) {
      throw InputError(source, fmt::format("{} {} is odd: give the split {} explicitly", sbs ? "width" : "height",
                                           extent, sbs ? "column" : "row"));
    }
    split = extent / 2;
  }
  if (split <= 0 || split >= extent) {
    throw InputError(source, fmt::format("split at {} is outside the frame (size {})", split, extent));
  }
  const cv::Rect first = sbs ? cv::Rect(0, 0, split, frame.rows) : cv::Rect(0, 0, frame.cols, split);
  const cv::Rect second = sbs ? cv::Rect(split, 0, frame.cols - split, frame.rows)
                              : cv::Rect(0, split, frame.cols, frame.rows - split);
  StereoFrame out;
  out.left = frame(options.first_is_left ? first : second).clone();
  out.right = frame(options.first_is_left ? second : first).clone();
  return out;
}

CompositeLayout ParseCompositeLayout(const std::string& name) {
  if (name == "sbs" || name == "side-by-side") return CompositeLayout::kSideBySide;
  if (name == "tb" || name == "top-bottom") return CompositeLayout::kTopBottom;
  throw OptionsError(fmt::format("unknown composite layout '{}' (use side-by-side or top-bottom)", name));
}

}  // namespace vitrine::calib
