#pragma once
// Undistort + rectify stereo pairs with the maps of a calibration (initUndistortRectifyMap).
#include <string>

#include "vitrine/calib/composite.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::calib {

class Rectifier {
 public:
  // Computes Bouguet rectification first when `calib` has none. Throws InputError for a broken calibration.
  explicit Rectifier(StereoCalibration calib, double alpha = 0);

  // Throws InputError naming `source` when the images do not have the calibrated size.
  StereoFrame Rectify(const cv::Mat& left, const cv::Mat& right, const std::string& source = "stereo pair") const;

  const StereoCalibration& calibration() const { return calib_; }

 private:
  StereoCalibration calib_;
  cv::Mat map_left_x_, map_left_y_, map_right_x_, map_right_y_;
};

// Side-by-side image of a rectified pair with horizontal lines every `spacing` rows
// (matching features must lie on the same line).
cv::Mat MakeEpipolarPreview(const StereoFrame& rectified, int spacing = 32);

}  // namespace vitrine::calib
