#pragma once
// Chessboard corner detection (OpenCV findChessboardCorners + cornerSubPix).
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace vitrine::calib {

// Most inner corners along a board side (a bound on the points a board spec allocates).
constexpr int kMaxBoardCorners = 200;

struct BoardSpec {
  cv::Size inner_corners{9, 6};  // corners per row x per column
  double square_size = 1.0;      // in the unit the calibration should use (e.g. metres)
  void Check() const;
  // Board corners on the z = 0 plane, in the order findChessboardCorners returns them.
  std::vector<cv::Point3f> ObjectPoints() const;
};

BoardSpec ParseBoardSpec(const std::string& corners /* "9x6" */, double square_size);

struct ChessboardOptions {
  int subpix_half_window = 11;  // cornerSubPix winSize (half size, as OpenCV takes it); 11 as OpenCV's stereo sample
  bool fast_check = false;
  void Check() const;
};

// Corners of the board in `image` (grayscale or colour), sub-pixel refined; nullopt when not found.
std::optional<std::vector<cv::Point2f>> DetectChessboard(const cv::Mat& image, const BoardSpec& board,
                                                         const ChessboardOptions& options = {});

}  // namespace vitrine::calib
