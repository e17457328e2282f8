#include "vitrine/calib/chessboard.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine::calib {

void BoardSpec::Check() const {
  ProblemList p("chessboard");
  p.Require(inner_corners.width >= 2 && inner_corners.height >= 2 && inner_corners.width <= kMaxBoardCorners &&
                inner_corners.height <= kMaxBoardCorners,
            fmt::format("--board needs 2 to {} inner corners each way, got {}x{}", kMaxBoardCorners, inner_corners.width,
                        inner_corners.height));
  p.Require(inner_corners.width != inner_corners.height, "--board: a square board (NxN corners) has an ambiguous orientation");
  p.Require(std::isfinite(square_size) && square_size > 0, fmt::format("--square must be positive and finite, got {}", square_size));
  p.ThrowIfAny();
}

std::vector<cv::Point3f> BoardSpec::ObjectPoints() const {
  std::vector<cv::Point3f> points;
  points.reserve(static_cast<std::size_t>(inner_corners.area()));
  for (int r = 0; r < inner_corners.height; ++r) {
    for (int c = 0; c < inner_corners.width; ++c) {
      points.emplace_back(static_cast<float>(c * square_size), static_cast<float>(r * square_size), 0.0f);
    }
  }
  return points;
}

BoardSpec ParseBoardSpec(const std::string& corners, double square_size) {
  BoardSpec b;
  char x = 0;
  std::istringstream in(corners);
  int w = 0, h = 0;
  in >> w >> x >> h;
  if (!in || (x != 'x' && x != 'X') || !in.eof()) {
    throw OptionsError(fmt::format("board '{}' must be given as COLSxROWS inner corners, e.g. 9x6", corners));
  }
  b.inner_corners = {w, h};
  b.square_size = square_size;
  b.Check();
  return b;
}

void ChessboardOptions::Check() const {
  ProblemList p("chessboard options");
  p.Require(subpix_half_window >= 1 && subpix_half_window <= 50,
            fmt::format("--subpix-window must be in [1, 50], got {}", subpix_half_window));
  p.ThrowIfAny();
}

std::optional<std::vector<cv::Point2f>> DetectChessboard(const cv::Mat& image, const BoardSpec& board,
                                                         const ChessboardOptions& options) {
  board.Check();
  options.Check();
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  std::vector<cv::Point2f> corners;
  int flags = cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE;
  if (options.fast_check) flags |= cv::CALIB_CB_FAST_CHECK;
  if (!cv::findChessboardCorners(gray, board.inner_corners, corners, flags)) return std::nullopt;
  const int half = options.subpix_half_window;
  cv::cornerSubPix(gray, corners, {half, half}, {-1, -1},
                   cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 30, 0.01));
  return corners;
}

}  // namespace vitrine::calib
