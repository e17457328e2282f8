#pragma once
// Calibration of a stereo rig (OpenCV conventions) and its YAML I/O.
// The file is plain OpenCV FileStorage YAML with the names OpenCV users expect
// (K1, D1, K2, D2, R, T, E, F, R1, R2, P1, P2, Q, image_width, image_height), so
// `cv::FileStorage("calib.yaml", READ)["K1"]` works outside Vitrine too.
#include <opencv2/core.hpp>
#include <string>

#include "vitrine/core/file_util.h"

namespace vitrine {

struct StereoCalibration {
  cv::Size image_size;  // size of each (left/right) view
  cv::Mat K1, D1, K2, D2;  // intrinsics 3x3, distortion 1xN (N in 4,5,8,12,14)
  cv::Mat R, T;            // right camera from left: x_r = R x_l + T (T in board units, e.g. metres)
  cv::Mat E, F;            // essential / fundamental matrices
  cv::Mat R1, R2, P1, P2, Q;  // Bouguet rectification (may be empty before rectification)
  double rms_px = -1;         // stereo reprojection RMS, -1 = unknown

  bool HasRectification() const { return !R1.empty(); }
  // Signed horizontal baseline T_x (negative for a normal left/right rig).
  double BaselineX() const;
  // Length of T.
  double BaselineLength() const;
  // Rectified focal length (P1(0,0)), or K1(0,0) without rectification.
  double RectifiedFocal() const;

  // Throws InputError naming `source` when a matrix has a wrong shape or
  // non-finite values, or the parts are mutually inconsistent.
  void Check(const std::string& source = "stereo calibration") const;

  // An ideal, already rectified rig: identical pinhole cameras, no distortion,
  // right camera shifted by `baseline` along x (T = (-baseline, 0, 0)).
  static StereoCalibration Ideal(cv::Size size, double focal, double cx, double cy, double baseline);
};

void SaveStereoCalibration(const fs::path& path, const StereoCalibration& calib);
// Throws InputError naming the file and the field for missing/invalid content.
StereoCalibration LoadStereoCalibration(const fs::path& path);
// The same, from the file's text: OpenCV FileStorage YAML (or JSON), read with yaml-cpp; XML
// FileStorage files are refused (OpenCV's parser is not given untrusted text). `name` is used in messages.
StereoCalibration ParseStereoCalibration(const std::string& text, const std::string& name);

}  // namespace vitrine
