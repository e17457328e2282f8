#pragma once
// Length measurement in reconstructions against known values (`vitrine measure`).
//
// Pairs come from a CSV with a header naming its columns:
//   3D points:     label,x1,y1,z1,x2,y2,z2,true    (cloud units, e.g. metres)
//   image pixels:  label,u1,v1,u2,v2,true          (left rectified image; needs a disparity map + Q)
// The measured length is the distance between the two ends; with a cloud, each end is
// snapped to the centroid of the cloud points within a radius (robust to picking noise).
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::cloud {

struct LengthPair {
  std::string label;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();  // 3D ends (pixel mode: (u, v, 0))
  double true_length = 0;
};

struct LengthPairs {
  bool pixels = false;  // ends are (u, v) pixels, not 3D points
  std::vector<LengthPair> pairs;
};

struct LengthRow {
  std::string label;
  double measured = 0, true_length = 0, deviation = 0;  // deviation = measured - true
};

struct LengthSummary {
  std::size_t count = 0;
  double mean = 0, mean_abs = 0, max_abs = 0, std = 0;  // of the deviations
  double mean_abs_percent = 0;                           // mean of |deviation| / true * 100
};

// Throws InputError naming the file and line for malformed content.
LengthPairs ReadLengthPairsCsv(const fs::path& path);
// The same, from the file's text (`name` is used in error messages).
LengthPairs ParseLengthPairsCsv(const std::string& text, const std::string& name);

// Measures 3D pairs; with `cloud`, ends are snapped to the centroid of its points within
// `snap_radius` (InputError naming the pair when there are none).
std::vector<LengthRow> MeasureLengths(const std::vector<LengthPair>& pairs, const PointCloud* cloud = nullptr,
                                      double snap_radius = 0.01);

// 3D point at a (sub-)pixel of the left rectified image: median of the valid
// disparities in a (2*half_window+1)^2 window, reprojected with Q. Throws InputError
// when the window holds no valid disparity.
Eigen::Vector3d PointAtPixel(const cv::Mat& disparity, const cv::Mat& Q, const cv::Point2d& pixel, int half_window = 2);
// Pixel pairs -> 3D pairs through the disparity map.
std::vector<LengthPair> PixelPairsTo3D(const std::vector<LengthPair>& pixel_pairs, const cv::Mat& disparity,
                                       const cv::Mat& Q, int half_window = 2);

// Chessboard spans of 1..max_span squares along rows and columns between inner corners
// (row-major, `cols` x `rows`, as cv::findChessboardCorners returns them).
std::vector<LengthPair> ChessboardSpans(const std::vector<Eigen::Vector3d>& corners, int cols, int rows, double square,
                                        int max_span = 8);

// 3D corners of a chessboard seen in a rectified pair: disparity = x_left - x_right per corner, then Q.
std::vector<Eigen::Vector3d> TriangulateRectified(const std::vector<cv::Point2f>& left,
                                                  const std::vector<cv::Point2f>& right, const cv::Mat& Q);

// `vitrine measure --chessboard-*`: spans between the inner corners of one chessboard seen by a
// calibrated, rectified stereo rig, with the true lengths k * square.
struct ChessboardMeasureOptions {
  int cols = 9, rows = 6;  // inner corners per row x per column (cv::findChessboardCorners order)
  double square = 0.025;   // square size, in the calibration's units
  int max_span = 8;        // longest span, in squares
  // The corners were found in the raw images (the detector is most reliable there: rectification
  // crops boards at the border); map them into rectified coordinates with K, D, R1/R2, P1/P2.
  bool rectify = false;
  int window = 2;  // disparity mode: half size of the median window per corner (PointAtPixel)
  void Check() const;
};

// 3D corners come from the right view's corners (triangulated: disparity = x_left - x_right; a
// right view numbered from the opposite end, as the detector may do, is reversed first) or,
// without right corners, from `disparity` (the left rectified image's map) at each left corner.
// Throws OptionsError when neither is given, InputError for a calibration without Q or corner
// counts that do not match the board.
std::vector<LengthPair> ChessboardSpanPairs(const std::vector<cv::Point2f>& left_corners,
                                            const std::vector<cv::Point2f>* right_corners, const cv::Mat* disparity,
                                            const StereoCalibration& calib, const ChessboardMeasureOptions& options);

LengthSummary Summarise(const std::vector<LengthRow>& rows);
// CSV: label,measured,true,deviation,deviation_percent then summary lines ("# mean ...").
std::string FormatLengthReport(const std::vector<LengthRow>& rows, const LengthSummary& summary);

}  // namespace vitrine::cloud
