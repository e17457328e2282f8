#pragma once
// Test helpers for the S-ELAS tests (header only, used by *_test.cc): synthetic
// textured stereo pairs with known disparity, and a bad-pixel metric.
#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace vitrine::stereo::testing {

// Deterministic random texture (blurred noise, full contrast), 8-bit grey.
inline cv::Mat MakeTexture(cv::Size size, unsigned seed = 1, double blur = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dist(0, 255);
  cv::Mat t(size, CV_8UC1);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) t.at<uint8_t>(v, u) = static_cast<uint8_t>(dist(rng));
  cv::Mat f;
  t.convertTo(f, CV_32F);
  if (blur > 0) cv::GaussianBlur(f, f, cv::Size(), blur);
  cv::normalize(f, f, 0, 255, cv::NORM_MINMAX);
  f.convertTo(t, CV_8U);
  return t;
}

// Pair with left(x, y) = right(x - d(x, y), y): `right` is the texture itself, `left` is
// resampled (linear) from it. gt holds d for the left image.
struct SyntheticPair {
  cv::Mat left, right;
  cv::Mat1f gt;
};

inline SyntheticPair MakePair(cv::Size size, const std::function<float(int u, int v)>& disparity, unsigned seed = 1) {
  SyntheticPair p;
  p.right = MakeTexture(size, seed);
  p.gt = cv::Mat1f(size);
  cv::Mat1f mx(size), my(size);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      p.gt(v, u) = disparity(u, v);
      mx(v, u) = u - p.gt(v, u);
      my(v, u) = static_cast<float>(v);
    }
  cv::remap(p.right, p.left, mx, my, cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return p;
}

// Two fronto-parallel layers with real occlusion: a background at disparity d_back and
// a foreground rectangle (left-image coordinates) at d_front, each with its own texture.
inline SyntheticPair MakeLayeredPair(cv::Size size, cv::Rect front, int d_back, int d_front, unsigned seed = 1) {
  const cv::Mat back_tex = MakeTexture({size.width + 2 * d_front + 8, size.height}, seed);
  const cv::Mat front_tex = MakeTexture({size.width + 2 * d_front + 8, size.height}, seed + 100);
  const int o = d_front + 4;  // texture x = image x + o keeps indices positive
  SyntheticPair p;
  p.left.create(size, CV_8UC1);
  p.right.create(size, CV_8UC1);
  p.gt = cv::Mat1f(size);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      const bool in_front = front.contains({u, v});
      p.gt(v, u) = static_cast<float>(in_front ? d_front : d_back);
      // Scene point seen at left u lies at texture x = u - d (right-image coordinates).
      p.left.at<uint8_t>(v, u) = in_front ? front_tex.at<uint8_t>(v, u - d_front + o) : back_tex.at<uint8_t>(v, u - d_back + o);
      // Right image: the foreground occupies [front.x - d_front, front.x + width - d_front).
      const bool right_front = v >= front.y && v < front.y + front.height && u >= front.x - d_front &&
                               u < front.x + front.width - d_front;
      p.right.at<uint8_t>(v, u) = right_front ? front_tex.at<uint8_t>(v, u + o) : back_tex.at<uint8_t>(v, u + o);
    }
  return p;
}

// % of pixels in `roi` with |d - gt| > t (no estimate = bad).
inline double BadPercent(const cv::Mat1f& d, const cv::Mat1f& gt, double t, cv::Rect roi) {
  long bad = 0, n = 0;
  for (int v = roi.y; v < roi.y + roi.height; ++v)
    for (int u = roi.x; u < roi.x + roi.width; ++u) {
      if (!std::isfinite(gt(v, u))) continue;
      ++n;
      if (!std::isfinite(d(v, u)) || std::abs(d(v, u) - gt(v, u)) > t) ++bad;
    }
  return n ? 100.0 * bad / n : 0;
}

inline double Density(const cv::Mat1f& d) {
  long n = 0;
  for (int v = 0; v < d.rows; ++v)
    for (int u = 0; u < d.cols; ++u) n += std::isfinite(d(v, u));
  return 100.0 * n / d.total();
}

}  // namespace vitrine::stereo::testing
