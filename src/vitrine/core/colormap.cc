#include "vitrine/core/colormap.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine {

cv::Mat ColorizeScalarField(const cv::Mat& field, const ColormapOptions& options) {
  if (field.empty() || field.type() != CV_32FC1) throw Error("ColorizeScalarField: expects a non-empty CV_32FC1 image");
  const cv::Mat valid = (field == field) & (cv::abs(field) != std::numeric_limits<float>::infinity());
  double lo = options.min_value, hi = options.max_value;
  if (hi <= lo) {
    double mn = 0, mx = 1;
    if (cv::countNonZero(valid) > 0) cv::minMaxLoc(field, &mn, &mx, nullptr, nullptr, valid);
    lo = mn;
    hi = mx > mn ? mx : mn + 1;
  }
  cv::Mat scaled;
  field.convertTo(scaled, CV_8U, 255.0 / (hi - lo), -lo * 255.0 / (hi - lo));
  cv::Mat color;
  cv::applyColorMap(scaled, color, options.colormap);
  color.setTo(options.invalid_color, ~valid);
  if (!options.legend) return color;

  // Colour bar below the image with five labelled ticks.
  const int bar_h = 14, text_h = 22, margin = 10;
  const int width = color.cols;
  cv::Mat legend(bar_h + text_h + 8, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int x0 = margin, x1 = std::max(x0 + 1, width - margin);
  cv::Mat ramp(1, x1 - x0, CV_8U);
  for (int x = 0; x < ramp.cols; ++x) ramp.at<uchar>(x) = static_cast<uchar>(255.0 * x / std::max(1, ramp.cols - 1));
  cv::Mat ramp_color;
  cv::applyColorMap(ramp, ramp_color, options.colormap);
  cv::resize(ramp_color, ramp_color, cv::Size(ramp.cols, bar_h), 0, 0, cv::INTER_NEAREST);
  ramp_color.copyTo(legend(cv::Rect(x0, 4, ramp.cols, bar_h)));
  const double font = width < 400 ? 0.35 : 0.45;
  for (int k = 0; k <= 4; ++k) {
    const double v = lo + (hi - lo) * k / 4.0;
    const int x = x0 + (x1 - x0 - 1) * k / 4;
    cv::line(legend, {x, 4 + bar_h}, {x, 8 + bar_h}, cv::Scalar(0, 0, 0));
    std::string label = fmt::format("{:.4g}", v);
    if (k == 4) label += " " + options.unit;
    int base = 0;
    const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, font, 1, &base);
    const int tx = std::clamp(x - ts.width / 2, 0, std::max(0, width - ts.width));
    cv::putText(legend, label, {tx, 8 + bar_h + ts.height + 2}, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
  cv::Mat out;
  cv::vconcat(color, legend, out);
  return out;
}

}  // namespace vitrine
