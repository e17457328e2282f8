#include "vitrine/cloud/measure.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <sstream>

#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::stringstream ss(line);
  while (std::getline(ss, cell, ',')) {
    const auto b = cell.find_first_not_of(" \t\r");
    const auto e = cell.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
  }
  return out;
}

double ParseNumber(const std::string& s, const std::string& where) {
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v)) {
    throw InputError(where, fmt::format("'{}' is not a number", s));
  }
  return v;
}

}  // namespace

LengthPairs ReadLengthPairsCsv(const fs::path& path) { return ParseLengthPairsCsv(ReadFile(path), path.string()); }

LengthPairs ParseLengthPairsCsv(const std::string& text, const std::string& name) {
  std::stringstream in(text);
  std::string line;
  std::vector<std::string> header;
  int line_no = 0;
  while (header.empty() && std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    header = SplitCsv(line);
  }
  const std::vector<std::string> xyz = {"label", "x1", "y1", "z1", "x2", "y2", "z2", "true"};
  const std::vector<std::string> uv = {"label", "u1", "v1", "u2", "v2", "true"};
  LengthPairs result;
  if (header == uv) {
    result.pixels = true;
  } else if (header != xyz) {
    throw InputError(name, "header must be 'label,x1,y1,z1,x2,y2,z2,true' or 'label,u1,v1,u2,v2,true'");
  }
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    const auto cells = SplitCsv(line);
    const std::string where = fmt::format("{}:{}", name, line_no);
    if (cells.size() != header.size()) throw InputError(where, fmt::format("{} columns, expected {}", cells.size(), header.size()));
    LengthPair p;
    p.label = cells[0];
    std::vector<double> v;
    for (std::size_t i = 1; i < cells.size(); ++i) v.push_back(ParseNumber(cells[i], where));
    if (result.pixels) {
      p.a = {v[0], v[1], 0};
      p.b = {v[2], v[3], 0};
    } else {
      p.a = {v[0], v[1], v[2]};
      p.b = {v[3], v[4], v[5]};
    }
    p.true_length = v.back();
    if (!(p.true_length > 0)) throw InputError(where, "true length must be > 0");
    result.pairs.push_back(std::move(p));
  }
  if (result.pairs.empty()) throw InputError(name, "no pairs");
  return result;
}

std::vector<LengthRow> MeasureLengths(const std::vector<LengthPair>& pairs, const PointCloud* cloud, double snap_radius) {
  std::unique_ptr<PointGrid> grid;
  if (cloud) {
    if (cloud->empty()) throw InputError("cloud", "is empty");
    if (!(snap_radius > 0)) throw OptionsError("snap radius must be > 0");
    grid = std::make_unique<PointGrid>(cloud->points, snap_radius);
  }
  auto snap = [&](const Eigen::Vector3d& p, const std::string& label) -> Eigen::Vector3d {
    if (!grid) return p;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
    const double r2 = snap_radius * snap_radius;
    grid->ForEachNeighbourCell(p.cast<float>(), snap_radius, [&](const Eigen::Vector3f* pts, const std::uint32_t*,
                                                                  std::uint32_t count) {
      for (std::uint32_t j = 0; j < count; ++j) {
        const Eigen::Vector3d q = pts[j].cast<double>();
        if ((q - p).squaredNorm() <= r2) {
          sum += q;
          ++n;
        }
      }
      return true;
    });
    if (n == 0) throw InputError(label, fmt::format("no cloud point within {} of ({}, {}, {})", snap_radius, p.x(), p.y(), p.z()));
    return sum / n;
  };
  std::vector<LengthRow> rows;
  for (const auto& p : pairs) {
    LengthRow r;
    r.label = p.label;
    r.measured = (snap(p.a, p.label) - snap(p.b, p.label)).norm();
    r.true_length = p.true_length;
    r.deviation = r.measured - r.true_length;
    rows.push_back(r);
  }
  return rows;
}

Eigen::Vector3d PointAtPixel(const cv::Mat& disparity, const cv::Mat& Q_in, const cv::Point2d& px, int half_window) {
  if (disparity.type() != CV_32FC1) throw InputError("disparity", "must be CV_32F");
  if (Q_in.rows != 4 || Q_in.cols != 4) throw InputError("Q", "must be 4x4");
  cv::Matx44d Q;
  Q_in.convertTo(cv::Mat(4, 4, CV_64F, Q.val), CV_64F);
  const int u0 = static_cast<int>(std::lround(px.x)), v0 = static_cast<int>(std::lround(px.y));
  std::vector<float> values;
  for (int v = v0 - half_window; v <= v0 + half_window; ++v) {
    for (int u = u0 - half_window; u <= u0 + half_window; ++u) {
      if (u < 0 || v < 0 || u >= disparity.cols || v >= disparity.rows) continue;
      const float d = disparity.at<float>(v, u);
      if (std::isfinite(d) && d > 0) values.push_back(d);
    }
  }
  if (values.empty()) throw InputError(fmt::format("pixel ({:.1f}, {:.1f})", px.x, px.y), "no valid disparity around it");
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  const double d = values[values.size() / 2];
  const cv::Vec4d h = Q * cv::Vec4d(px.x, px.y, d, 1.0);
  return {h[0] / h[3], h[1] / h[3], h[2] / h[3]};
}

std::vector<LengthPair> PixelPairsTo3D(const std::vector<LengthPair>& pixel_pairs, const cv::Mat& disparity,
                                       const cv::Mat& Q, int half_window) {
  std::vector<LengthPair> out;
  for (const auto& p : pixel_pairs) {
    LengthPair q = p;
    q.a = PointAtPixel(disparity, Q, {p.a.x(), p.a.y()}, half_window);
    q.b = PointAtPixel(disparity, Q, {p.b.x(), p.b.y()}, half_window);
    out.push_back(q);
  }
  return out;
}

std::vector<LengthPair> ChessboardSpans(const std::vector<Eigen::Vector3d>& corners, int cols, int rows, double square,
                                        int max_span) {
  if (static_cast<int>(corners.size()) != cols * rows) {
    throw InputError("chessboard", fmt::format("{} corners for a {}x{} board", corners.size(), cols, rows));
  }
  std::vector<LengthPair> out;
  for (int k = 1; k <= max_span; ++k) {
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c + k < cols; ++c) {
        out.push_back({fmt::format("row{}_c{}-c{}", r, c, c + k), corners[r * cols + c], corners[r * cols + c + k], k * square});
      }
    }
    for (int c = 0; c < cols; ++c) {
      for (int r = 0; r + k < rows; ++r) {
        out.push_back({fmt::format("col{}_r{}-r{}", c, r, r + k), corners[r * cols + c], corners[(r + k) * cols + c], k * square});
      }
    }
  }
  return out;
}

std::vector<Eigen::Vector3d> TriangulateRectified(const std::vector<cv::Point2f>& left,
                                                  const std::vector<cv::Point2f>& right, const cv::Mat& Q_in) {
  if (left.size() != right.size()) throw InputError("chessboard corners", "left and right counts differ");
  cv::Matx44d Q;
  Q_in.convertTo(cv::Mat(4, 4, CV_64F, Q.val), CV_64F);
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < left.size(); ++i) {
    const double d = left[i].x - right[i].x;
    const cv::Vec4d h = Q * cv::Vec4d(left[i].x, left[i].y, d, 1.0);
    out.emplace_back(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
  }
  return out;
}

void ChessboardMeasureOptions::Check() const {
  ProblemList problems("chessboard measure options");
  problems.Require(cols >= 2 && rows >= 2, "the board needs at least 2x2 inner corners");
  problems.Require(square > 0 && std::isfinite(square), "square must be > 0");
  problems.Require(max_span >= 1, "max_span must be >= 1");
  problems.Require(window >= 0, "window must be >= 0");
  problems.ThrowIfAny();
}

std::vector<LengthPair> ChessboardSpanPairs(const std::vector<cv::Point2f>& left_corners,
                                            const std::vector<cv::Point2f>* right_corners, const cv::Mat* disparity,
                                            const StereoCalibration& calib, const ChessboardMeasureOptions& o) {
  o.Check();
  if (!right_corners && (!disparity || disparity->empty())) {
    throw OptionsError("chessboard spans need the right view's corners or a disparity map");
  }
  if (!calib.HasRectification() || calib.Q.empty()) throw InputError("calibration", "has no rectification (Q)");
  const std::size_t expected = static_cast<std::size_t>(o.cols) * o.rows;
  auto check_count = [&](const std::vector<cv::Point2f>& c, const char* view) {
    if (c.size() != expected) {
      throw InputError(fmt::format("{} chessboard corners", view), fmt::format("{} corners for a {}x{} board", c.size(), o.cols, o.rows));
    }
  };
  auto rectified = [&](const std::vector<cv::Point2f>& raw, bool right) {
    if (!o.rectify) return raw;
    std::vector<cv::Point2f> out;
    cv::undistortPoints(raw, out, right ? calib.K2 : calib.K1, right ? calib.D2 : calib.D1, right ? calib.R2 : calib.R1,
                        right ? calib.P2 : calib.P1);
    return out;
  };
  check_count(left_corners, "left");
  const std::vector<cv::Point2f> left = rectified(left_corners, false);
  std::vector<Eigen::Vector3d> corners3d;
  if (right_corners) {
    check_count(*right_corners, "right");
    std::vector<cv::Point2f> right = rectified(*right_corners, true);
    // In a rectified pair a corner keeps its row in both views, so the first left corner's row
    // tells which end the right view was numbered from.
    if (std::abs(left.front().y - right.front().y) > std::abs(left.front().y - right.back().y)) {
      std::reverse(right.begin(), right.end());
    }
    corners3d = TriangulateRectified(left, right, calib.Q);
  } else {
    for (const auto& c : left) corners3d.push_back(PointAtPixel(*disparity, calib.Q, {c.x, c.y}, o.window));
  }
  return ChessboardSpans(corners3d, o.cols, o.rows, o.square, o.max_span);
}

LengthSummary Summarise(const std::vector<LengthRow>& rows) {
  LengthSummary s;
  s.count = rows.size();
  if (rows.empty()) return s;
  for (const auto& r : rows) {
    s.mean += r.deviation;
    s.mean_abs += std::abs(r.deviation);
    s.max_abs = std::max(s.max_abs, std::abs(r.deviation));
    s.mean_abs_percent += 100.0 * std::abs(r.deviation) / r.true_length;
  }
  s.mean /= rows.size();
  s.mean_abs /= rows.size();
  s.mean_abs_percent /= rows.size();
  double var = 0;
  for (const auto& r : rows) var += (r.deviation - s.mean) * (r.deviation - s.mean);
  s.std = rows.size() > 1 ? std::sqrt(var / (rows.size() - 1)) : 0.0;
  return s;
}

std::string FormatLengthReport(const std::vector<LengthRow>& rows, const LengthSummary& s) {
  std::string out = "label,measured,true,deviation,deviation_percent\n";
  for (const auto& r : rows) {
    out += fmt::format("{},{:.6f},{:.6f},{:.6f},{:.3f}\n", r.label, r.measured, r.true_length, r.deviation,
                       100.0 * r.deviation / r.true_length);
  }
  out += fmt::format("# count {}\n# mean {:.6f}\n# mean_abs {:.6f}\n# max_abs {:.6f}\n# std {:.6f}\n# mean_abs_percent {:.3f}\n",
                     s.count, s.mean, s.mean_abs, s.max_abs, s.std, s.mean_abs_percent);
  return out;
}

}  // namespace vitrine::cloud
