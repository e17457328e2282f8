#include "vitrine/slam/features.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/slam/geometry.h"

namespace vitrine::slam {

void FeatureOptions::Check() const {
  ProblemList problems("feature options");
  problems.Require(features >= 50, "--features must be at least 50 (got " + std::to_string(features) + ")");
  problems.Require(scale_factor > 1.0 && scale_factor < 2.0, "the feature scale factor must be in (1, 2)");
  problems.Require(levels >= 1 && levels <= 12, "the feature pyramid must have 1..12 levels");
  problems.Require(fast_threshold >= 1 && min_fast_threshold >= 1 && min_fast_threshold <= fast_threshold,
                   "FAST thresholds must be positive, the minimum at most the threshold");
  problems.Require(cell_size >= 8, "the feature cell size must be at least 8 pixels");
  problems.ThrowIfAny();
}

ScalePyramid::ScalePyramid(const FeatureOptions& options) {
  scale.resize(options.levels);
  sigma2.resize(options.levels);
  inv_sigma2.resize(options.levels);
  for (int i = 0; i < options.levels; ++i) {
    scale[i] = std::pow(options.scale_factor, i);
    sigma2[i] = scale[i] * scale[i];
    inv_sigma2[i] = 1.0 / sigma2[i];
  }
}

int DescriptorDistance(const unsigned char* a, const unsigned char* b) {
  int distance = 0;
  for (int i = 0; i < 32; i += 8) {
    std::uint64_t x, y;
    std::memcpy(&x, a + i, 8);
    std::memcpy(&y, b + i, 8);
    distance += std::popcount(x ^ y);
  }
  return distance;
}

namespace {

constexpr int kPatchSize = 31;
constexpr int kHalfPatch = 15;
constexpr int kEdge = 19;

// Intensity-centroid orientation (Rublee et al.), degrees in [0, 360).
float IcAngle(const cv::Mat& image, cv::Point2f pt, const std::array<int, kHalfPatch + 1>& umax) {
  int m01 = 0, m10 = 0;
  const int cx = cvRound(pt.x), cy = cvRound(pt.y);
  const unsigned char* center = image.ptr<unsigned char>(cy) + cx;
  for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * center[u];
  const int step = static_cast<int>(image.step1());
  for (int v = 1; v <= kHalfPatch; ++v) {
    int v_sum = 0;
    const int d = umax[v];
    for (int u = -d; u <= d; ++u) {
      const int val_plus = center[u + v * step], val_minus = center[u - v * step];
      v_sum += (val_plus - val_minus);
      m10 += u * (val_plus + val_minus);
    }
    m01 += v * v_sum;
  }
  float angle = cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10));
  return angle;
}

}  // namespace

struct OrbExtractor::Impl {
  cv::Ptr<cv::ORB> orb;
  std::array<int, kHalfPatch + 1> umax{};
  std::vector<cv::Mat> pyramid;
  std::vector<int> level_features;
};

OrbExtractor::OrbExtractor(const FeatureOptions& options) : options_(options), pyramid_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
  impl_->orb = cv::ORB::create(options_.features, static_cast<float>(options_.scale_factor), options_.levels, kEdge, 0, 2,
                               cv::ORB::HARRIS_SCORE, kPatchSize, options_.fast_threshold);
  // Circular patch bounds, as in OpenCV's ORB.
  const int vmax = cvFloor(kHalfPatch * std::sqrt(2.0) / 2 + 1);
  const int vmin = cvCeil(kHalfPatch * std::sqrt(2.0) / 2);
  const double hp2 = kHalfPatch * kHalfPatch;
  for (int v = 0; v <= vmax; ++v) impl_->umax[v] = cvRound(std::sqrt(hp2 - v * v));
  for (int v = kHalfPatch, v0 = 0; v >= vmin; --v) {
    while (impl_->umax[v0] == impl_->umax[v0 + 1]) ++v0;
    impl_->umax[v] = v0;
    ++v0;
  }
  // Features per level in geometric proportion to the level's area (ORB-SLAM).
  const double factor = 1.0 / options_.scale_factor;
  double per_level = options_.features * (1 - factor) / (1 - std::pow(factor, options_.levels));
  int sum = 0;
  impl_->level_features.resize(options_.levels);
  for (int level = 0; level + 1 < options_.levels; ++level) {
    impl_->level_features[level] = cvRound(per_level);
    sum += impl_->level_features[level];
    per_level *= factor;
  }
  impl_->level_features[options_.levels - 1] = std::max(options_.features - sum, 0);
}

OrbExtractor::~OrbExtractor() = default;
OrbExtractor::OrbExtractor(OrbExtractor&&) noexcept = default;
OrbExtractor& OrbExtractor::operator=(OrbExtractor&&) noexcept = default;

void OrbExtractor::Extract(const cv::Mat& grey, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors) {
  CV_Assert(grey.type() == CV_8UC1);
  keypoints.clear();
  auto& pyr = impl_->pyramid;
  pyr.resize(options_.levels);
  pyr[0] = grey;
  for (int level = 1; level < options_.levels; ++level) {
    const double s = 1.0 / pyramid_.scale[level];
    cv::Size size(cvRound(grey.cols * s), cvRound(grey.rows * s));
    cv::resize(pyr[level - 1], pyr[level], size, 0, 0, cv::INTER_LINEAR);
  }
  const int cell = options_.cell_size;
  std::vector<cv::KeyPoint> cell_points;
  for (int level = 0; level < options_.levels; ++level) {
    const cv::Mat& image = pyr[level];
    const int min_x = kEdge, min_y = kEdge;
    const int max_x = image.cols - kEdge, max_y = image.rows - kEdge;
    if (max_x - min_x < 16 || max_y - min_y < 16) continue;
    const int cols = std::max(1, (max_x - min_x) / cell), rows = std::max(1, (max_y - min_y) / cell);
    const double cw = double(max_x - min_x) / cols, ch = double(max_y - min_y) / rows;
    // Candidates per cell, strongest first.
    std::vector<std::vector<cv::KeyPoint>> cells(static_cast<std::size_t>(cols * rows));
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        const int x0 = min_x + static_cast<int>(c * cw), y0 = min_y + static_cast<int>(r * ch);
        const int x1 = std::min(max_x, min_x + static_cast<int>((c + 1) * cw) + 6);
        const int y1 = std::min(max_y, min_y + static_cast<int>((r + 1) * ch) + 6);
        // FAST needs 3 pixels of border around each tested pixel.
        const cv::Rect roi(x0 - 3, y0 - 3, x1 - x0 + 6, y1 - y0 + 6);
        cell_points.clear();
        cv::FAST(image(roi), cell_points, options_.fast_threshold, true);
        if (cell_points.empty()) cv::FAST(image(roi), cell_points, options_.min_fast_threshold, true);
        auto& out = cells[static_cast<std::size_t>(r * cols + c)];
        for (auto& kp : cell_points) {
          const float x = kp.pt.x + roi.x, y = kp.pt.y + roi.y;
          if (x < x0 || x >= x1 - 6 + (c + 1 == cols ? 6 : 0) || y < y0 || y >= y1 - 6 + (r + 1 == rows ? 6 : 0)) continue;
          kp.pt = {x, y};
          out.push_back(kp);
        }
        std::stable_sort(out.begin(), out.end(), [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
      }
    }
    // Round-robin over the cells: the best of each, then the second best, ... up to the quota.
    const int quota = impl_->level_features[level];
    int taken = 0;
    std::vector<cv::KeyPoint> level_points;
    for (std::size_t rank = 0; taken < quota; ++rank) {
      bool any = false;
      for (auto& candidates : cells) {
        if (rank < candidates.size()) {
          any = true;
          level_points.push_back(candidates[rank]);
          if (++taken >= quota) break;
        }
      }
      if (!any) break;
    }
    const double scale = pyramid_.scale[level];
    if (options_.subpixel && !level_points.empty()) {
      // Corner positions to a fraction of a pixel (FAST gives whole pixels of the level).
      std::vector<cv::Point2f> corners(level_points.size());
      for (std::size_t i = 0; i < corners.size(); ++i) corners[i] = level_points[i].pt;
      cv::cornerSubPix(image, corners, cv::Size(2, 2), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.01));
      for (std::size_t i = 0; i < corners.size(); ++i) {
        const cv::Point2f d = corners[i] - level_points[i].pt;
        if (d.x * d.x + d.y * d.y <= 1.0f) level_points[i].pt = corners[i];  // a corner, not a drift along an edge
      }
    }
    for (auto& kp : level_points) {
      kp.angle = IcAngle(image, kp.pt, impl_->umax);
      kp.octave = level;
      kp.size = static_cast<float>(kPatchSize * scale);
      kp.pt.x = static_cast<float>(kp.pt.x * scale);
      kp.pt.y = static_cast<float>(kp.pt.y * scale);
      keypoints.push_back(kp);
    }
  }
  impl_->orb->detectAndCompute(grey, cv::noArray(), keypoints, descriptors, true);
}

void FrameFeatures::BuildGrid() {
  grid_.assign(kGridCols * kGridRows, {});
  cell_w_ = std::max(1e-6, (max_u - min_u) / kGridCols);
  cell_h_ = std::max(1e-6, (max_v - min_v) / kGridRows);
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    const int c = static_cast<int>((pixels[i].x() - min_u) / cell_w_), r = static_cast<int>((pixels[i].y() - min_v) / cell_h_);
    if (c < 0 || c >= kGridCols || r < 0 || r >= kGridRows) continue;
    grid_[r * kGridCols + c].push_back(static_cast<int>(i));
  }
}

std::vector<int> FrameFeatures::InArea(double u, double v, double radius, int min_level, int max_level) const {
  std::vector<int> out;
  if (grid_.empty()) return out;
  const int c0 = std::max(0, static_cast<int>(std::floor((u - min_u - radius) / cell_w_)));
  const int c1 = std::min(kGridCols - 1, static_cast<int>(std::ceil((u - min_u + radius) / cell_w_)));
  const int r0 = std::max(0, static_cast<int>(std::floor((v - min_v - radius) / cell_h_)));
  const int r1 = std::min(kGridRows - 1, static_cast<int>(std::ceil((v - min_v + radius) / cell_h_)));
  if (c0 > c1 || r0 > r1) return out;
  const double r2 = radius * radius;
  for (int r = r0; r <= r1; ++r) {
    for (int c = c0; c <= c1; ++c) {
      for (int i : grid_[r * kGridCols + c]) {
        const int level = keypoints[i].octave;
        if (min_level >= 0 && level < min_level) continue;
        if (max_level >= 0 && level > max_level) continue;
        const double du = pixels[i].x() - u, dv = pixels[i].y() - v;
        if (du * du + dv * dv <= r2) out.push_back(i);
      }
    }
  }
  return out;
}

namespace {

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.type() == CV_8UC1) return image;
  cv::Mat grey;
  if (image.type() == CV_8UC3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else if (image.type() == CV_8UC4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  else throw std::invalid_argument("SLAM features need an 8-bit grey or colour image");
  return grey;
}

void SetBounds(FrameFeatures& f, const PinholeCamera& camera, const std::vector<double>& distortion, int width, int height) {
  f.width = width;
  f.height = height;
  if (distortion.empty()) {
    f.min_u = 0, f.max_u = width, f.min_v = 0, f.max_v = height;
    return;
  }
  const std::vector<Eigen::Vector2d> corners = {{0, 0}, {double(width), 0}, {0, double(height)}, {double(width), double(height)}};
  const auto u = UndistortPixels(corners, camera, distortion);
  f.min_u = std::min(u[0].x(), u[2].x());
  f.max_u = std::max(u[1].x(), u[3].x());
  f.min_v = std::min(u[0].y(), u[1].y());
  f.max_v = std::max(u[2].y(), u[3].y());
}

}  // namespace

FrameFeatures ExtractRgbdFeatures(OrbExtractor& extractor, const cv::Mat& image, const cv::Mat& depth, const PinholeCamera& camera,
                                  const std::vector<double>& distortion, double virtual_baseline, double max_depth) {
  FrameFeatures f;
  const cv::Mat grey = ToGrey(image);
  extractor.Extract(grey, f.keypoints, f.descriptors);
  std::vector<Eigen::Vector2d> raw(f.keypoints.size());
  for (std::size_t i = 0; i < raw.size(); ++i) raw[i] = {f.keypoints[i].pt.x, f.keypoints[i].pt.y};
  f.pixels = distortion.empty() ? raw : UndistortPixels(raw, camera, distortion);
  f.depth.assign(f.keypoints.size(), -1.0f);
  f.right_u.assign(f.keypoints.size(), std::numeric_limits<float>::quiet_NaN());
  const double bf = camera.fx * virtual_baseline;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const int x = cvRound(raw[i].x()), y = cvRound(raw[i].y());
    if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) continue;
    const float z = depth.at<float>(y, x);
    if (!(z > 0.05f) || !std::isfinite(z) || (max_depth > 0 && z > max_depth)) continue;
    f.depth[i] = z;
    f.right_u[i] = static_cast<float>(f.pixels[i].x() - bf / z);
  }
  SetBounds(f, camera, distortion, grey.cols, grey.rows);
  f.BuildGrid();
  return f;
}

FrameFeatures ExtractStereoFeatures(OrbExtractor& left_extractor, OrbExtractor& right_extractor, const cv::Mat& left,
                                    const cv::Mat& right, const PinholeCamera& camera, double baseline,
                                    const StereoDepthOptions& options) {
  FrameFeatures f;
  const cv::Mat grey_l = ToGrey(left), grey_r = ToGrey(right);
  std::vector<cv::KeyPoint> right_kps;
  cv::Mat right_desc;
  ParallelFor(2, 2, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      if (i == 0) left_extractor.Extract(grey_l, f.keypoints, f.descriptors);
      else right_extractor.Extract(grey_r, right_kps, right_desc);
    }
  });
  const std::size_t n = f.keypoints.size();
  f.pixels.resize(n);
  for (std::size_t i = 0; i < n; ++i) f.pixels[i] = {f.keypoints[i].pt.x, f.keypoints[i].pt.y};
  f.depth.assign(n, -1.0f);
  f.right_u.assign(n, std::numeric_limits<float>::quiet_NaN());

  const ScalePyramid& pyr = left_extractor.pyramid();
  const double bf = camera.fx * baseline;
  const double min_disparity = 0.0;
  const double max_disparity = bf / std::max(options.min_depth, 1e-3);
  const double max_depth = options.max_depth > 0 ? options.max_depth : 1e9;
  // Right keypoints by row band.
  const int rows = grey_l.rows;
  std::vector<std::vector<int>> row_index(static_cast<std::size_t>(rows));
  for (std::size_t j = 0; j < right_kps.size(); ++j) {
    const auto& kp = right_kps[j];
    const float r = 2.0f * static_cast<float>(pyr.scale[kp.octave]);
    const int y0 = std::max(0, static_cast<int>(std::floor(kp.pt.y - r))), y1 = std::min(rows - 1, static_cast<int>(std::ceil(kp.pt.y + r)));
    for (int y = y0; y <= y1; ++y) row_index[y].push_back(static_cast<int>(j));
  }
  // Level images for the SAD refinement.
  std::vector<cv::Mat> pyr_l(pyr.scale.size()), pyr_r(pyr.scale.size());
  pyr_l[0] = grey_l;
  pyr_r[0] = grey_r;
  for (std::size_t level = 1; level < pyr.scale.size(); ++level) {
    const cv::Size size(cvRound(grey_l.cols / pyr.scale[level]), cvRound(grey_l.rows / pyr.scale[level]));
    cv::resize(pyr_l[level - 1], pyr_l[level], size, 0, 0, cv::INTER_LINEAR);
    cv::resize(pyr_r[level - 1], pyr_r[level], size, 0, 0, cv::INTER_LINEAR);
  }
  const int w = options.sad_window;
  std::vector<std::pair<int, int>> sad_of;  // (best SAD, left index)
  for (std::size_t i = 0; i < n; ++i) {
    const auto& kp = f.keypoints[i];
    const int y = cvRound(kp.pt.y);
    if (y < 0 || y >= rows) continue;
    const double u_l = kp.pt.x;
    const double min_u = u_l - max_disparity, max_u = u_l - min_disparity;
    int best = options.max_hamming + 1, best_j = -1;
    for (int j : row_index[y]) {
      const auto& rk = right_kps[j];
      if (rk.octave < kp.octave - 1 || rk.octave > kp.octave + 1) continue;
      if (rk.pt.x < min_u || rk.pt.x > max_u) continue;
      const int d = DescriptorDistance(f.descriptors.ptr(static_cast<int>(i)), right_desc.ptr(j));
      if (d < best) best = d, best_j = j;
    }
    if (best_j < 0) continue;
    // Sub-pixel refinement by SAD over a window at the keypoint's level.
    const int level = kp.octave;
    const double inv_scale = 1.0 / pyr.scale[level];
    const int sx = cvRound(kp.pt.x * inv_scale), sy = cvRound(kp.pt.y * inv_scale);
    const int sr = cvRound(right_kps[best_j].pt.x * inv_scale);
    const cv::Mat& il = pyr_l[level];
    const cv::Mat& ir = pyr_r[level];
    const int range = 5;
    if (sx - w < 0 || sx + w >= il.cols || sy - w < 0 || sy + w >= il.rows) continue;
    if (sr - range - w < 0 || sr + range + w >= ir.cols) continue;
    const cv::Mat patch_l = il(cv::Rect(sx - w, sy - w, 2 * w + 1, 2 * w + 1));
    const float center_l = patch_l.at<unsigned char>(w, w);
    std::array<float, 2 * 5 + 1> dists{};
    float best_sad = std::numeric_limits<float>::max();
    int best_inc = 0;
    for (int inc = -range; inc <= range; ++inc) {
      const cv::Mat patch_r = ir(cv::Rect(sr + inc - w, sy - w, 2 * w + 1, 2 * w + 1));
      const float center_r = patch_r.at<unsigned char>(w, w);
      float sad = 0;
      for (int r = 0; r < patch_l.rows; ++r) {
        const unsigned char* a = patch_l.ptr(r);
        const unsigned char* b = patch_r.ptr(r);
        for (int c = 0; c < patch_l.cols; ++c) sad += std::abs((a[c] - center_l) - (b[c] - center_r));
      }
      dists[inc + range] = sad;
      if (sad < best_sad) best_sad = sad, best_inc = inc;
    }
    if (best_inc == -range || best_inc == range) continue;
    const float d1 = dists[best_inc + range - 1], d2 = dists[best_inc + range], d3 = dists[best_inc + range + 1];
    const float denom = 2.0f * (d1 + d3 - 2.0f * d2);
    const float delta = denom != 0 ? (d1 - d3) / denom : 0.0f;
    if (delta < -1 || delta > 1) continue;
    const double u_r = (sr + best_inc + delta) * pyr.scale[level];
    double disparity = u_l - u_r;
    if (disparity < min_disparity || disparity >= max_disparity) continue;
    if (disparity <= 0) disparity = 0.01;
    const double z = bf / disparity;
    if (z > max_depth) continue;
    f.depth[i] = static_cast<float>(z);
    f.right_u[i] = static_cast<float>(u_r);
    sad_of.emplace_back(static_cast<int>(best_sad), static_cast<int>(i));
  }
  // Drop matches whose SAD is far above the median (ORB-SLAM's 1.5 * 1.4 * median).
  if (!sad_of.empty()) {
    std::vector<std::pair<int, int>> sorted = sad_of;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = 1.5 * 1.4 * sorted[sorted.size() / 2].first;
    for (const auto& [sad, i] : sad_of) {
      if (sad > limit) {
        f.depth[i] = -1;
        f.right_u[i] = std::numeric_limits<float>::quiet_NaN();
      }
    }
  }
  f.width = grey_l.cols;
  f.height = grey_l.rows;
  f.min_u = 0, f.max_u = f.width, f.min_v = 0, f.max_v = f.height;
  f.BuildGrid();
  return f;
}

}  // namespace vitrine::slam
