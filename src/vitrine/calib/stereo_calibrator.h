#pragma once
// Chessboard stereo calibration with OpenCV: per-camera calibrateCamera, then
// stereoCalibrate and Bouguet stereoRectify, with a report of what was used,
// the reprojection and rectified epipolar errors, and warnings for suspicious rigs.
#include <functional>
#include <string>
#include <vector>

#include "vitrine/calib/chessboard.h"
#include "vitrine/calib/composite.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::calib {

// One stereo view to calibrate from; `load` reads the images (throws InputError on bad files).
struct StereoImagePair {
  std::string name;
  std::function<StereoFrame()> load;
};

// Pairs left[i] with right[i]; throws InputError when the counts differ.
std::vector<StereoImagePair> PairsFromLists(const std::vector<fs::path>& left, const std::vector<fs::path>& right);
// Splits each composite frame.
std::vector<StereoImagePair> PairsFromComposites(const std::vector<fs::path>& frames, const CompositeOptions& options);

struct StereoCalibrationOptions {
  BoardSpec board;
  ChessboardOptions detection;
  int min_views = 5;           // fewer usable pairs is an error
  bool fix_intrinsic = true;   // mono calibration first, then stereoCalibrate with CALIB_FIX_INTRINSIC
  bool rational_model = false; // 8 distortion coefficients instead of 5 (wide-angle lenses)
  double rectify_alpha = 0;    // stereoRectify alpha: 0 keeps only valid pixels, 1 keeps all, -1 OpenCV's default
  double warn_rms_px = 1.0;    // warn above this stereo RMS
  double warn_epipolar_px = 1.0;
  // > 0: pairs whose per-view stereo RMS (the worse of the two views) exceeds this are
  // dropped and stereoCalibrate is run again on the rest (up to 3 rounds, never below
  // min_views). For rigs whose halves are not always exposed together: those pairs see
  // the board at two instants and bias R and T.
  double max_view_rms_px = 0;
  int threads = 0;             // corner detection threads (0 = all cores)
  void Check() const;
};

struct FrameReport {
  std::string name;
  bool used = false;
  std::string skip_reason;  // why it was not used
  double rms_left_px = -1, rms_right_px = -1;  // per-view stereo reprojection RMS
};

struct StereoCalibrationReport {
  StereoCalibration calibration;
  std::vector<FrameReport> frames;
  int used_views = 0;
  double mono_rms_left_px = 0, mono_rms_right_px = 0;
  double stereo_rms_px = 0;
  double epipolar_mean_px = 0, epipolar_max_px = 0;  // |y_left - y_right| of corners after rectification
  double baseline = 0;   // -T_x in board units: positive for a correct left/right assignment
  double focal_px = 0;   // rectified focal length
  cv::Rect valid_roi_left, valid_roi_right;
  std::vector<std::string> warnings;

  std::string FormatText() const;
  std::string ToJson() const;
};

StereoCalibrationReport CalibrateStereo(const std::vector<StereoImagePair>& pairs, const StereoCalibrationOptions& options);

// Adds Bouguet rectification (R1, R2, P1, P2, Q) to a calibration; returns the valid ROIs.
std::pair<cv::Rect, cv::Rect> ComputeRectification(StereoCalibration& calib, double alpha = 0);

// Mean and max |y_l - y_r| of matching points after undistortion + rectification.
std::pair<double, double> RectifiedEpipolarError(const StereoCalibration& calib,
                                                 const std::vector<std::vector<cv::Point2f>>& left,
                                                 const std::vector<std::vector<cv::Point2f>>& right);

}  // namespace vitrine::calib
