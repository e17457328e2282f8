#include "vitrine/calib/rectifier.h"

#include <fmt/format.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/calib/stereo_calibrator.h"
#include "vitrine/core/error.h"

namespace vitrine::calib {

Rectifier::Rectifier(StereoCalibration calib, double alpha) : calib_(std::move(calib)) {
  calib_.Check();
  if (!calib_.HasRectification()) ComputeRectification(calib_, alpha);
  cv::initUndistortRectifyMap(calib_.K1, calib_.D1, calib_.R1, calib_.P1, calib_.image_size, CV_16SC2, map_left_x_,
                              map_left_y_);
  cv::initUndistortRectifyMap(calib_.K2, calib_.D2, calib_.R2, calib_.P2, calib_.image_size, CV_16SC2, map_right_x_,
                              map_right_y_);
}

StereoFrame Rectifier::Rectify(const cv::Mat& left, const cv::Mat& right, const std::string& source) const {
  for (const auto* img : {&left, &right}) {
    if (img->size() != calib_.image_size) {
      throw InputError(source, fmt::format("{} image is {}x{} but the calibration is for {}x{}",
                                           img == &left ? "left" : "right", img->cols, img->rows,
                                           calib_.image_size.width, calib_.image_size.height));
    }
  }
  StereoFrame out;
  cv::remap(left, out.left, map_left_x_, map_left_y_, cv::INTER_LINEAR);
  cv::remap(right, out.right, map_right_x_, map_right_y_, cv::INTER_LINEAR);
  return out;
}

cv::Mat MakeEpipolarPreview(const StereoFrame& rectified, int spacing) {
  auto to_color = [](const cv::Mat& m) {
    cv::Mat c;
    if (m.channels() == 1) {
      cv::cvtColor(m, c, cv::COLOR_GRAY2BGR);
    } else {
      c = m.clone();
    }
    if (c.depth() != CV_8U) c.convertTo(c, CV_8U);
    return c;
  };
  cv::Mat preview;
  cv::hconcat(to_color(rectified.left), to_color(rectified.right), preview);
  for (int y = spacing / 2; y < preview.rows; y += spacing) {
    const cv::Scalar color((y * 37) % 255, (y * 91) % 255, 255 - (y * 53) % 255);
    cv::line(preview, {0, y}, {preview.cols - 1, y}, color, 1, cv::LINE_AA);
  }
  return preview;
}

}  // namespace vitrine::calib
