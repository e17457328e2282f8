#include "vitrine/stereo/disparity_filters.h"

#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <random>

#include "vitrine/stereo/descriptor.h"

namespace vitrine::stereo {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

TEST(DisparityFilters, SmallSegmentsAreRemoved) {
  cv::Mat1f d(20, 20, 5.f);
  d(cv::Rect(3, 3, 2, 3)).setTo(30.f);     // 6-pixel island
  d(cv::Rect(10, 10, 5, 5)).setTo(12.f);   // 25-pixel island
  const int removed = RemoveSmallSegments(d, 10, 1.f);
  EXPECT_EQ(removed, 6);
  EXPECT_FALSE(std::isfinite(d(4, 4)));
  EXPECT_EQ(d(12, 12), 12.f);
  EXPECT_EQ(d(0, 0), 5.f);
}

TEST(DisparityFilters, SegmentsFollowSmoothSlopes) {
  cv::Mat1f d(1, 30);
  for (int u = 0; u < 30; ++u) d(0, u) = 0.8f * u;  // one segment: neighbours within 1 px
  EXPECT_EQ(RemoveSmallSegments(d, 25, 1.f), 0);
}

TEST(DisparityFilters, LeftRightCheckKeepsConsistentPixels) {
  cv::Mat1f l(1, 10, 2.f), r(1, 10, 2.f);
  l(0, 5) = 6.f;   // points at r(0, -1 + ...) = r(0, -1)? u - d = -1 -> invalid
  l(0, 8) = 5.f;   // r(0, 3) = 2: inconsistent
  l(0, 0) = 2.f;   // u - d < 0
  const int removed = LeftRightCheck(l, r, 1.f);
  EXPECT_FALSE(std::isfinite(l(0, 8)));
  EXPECT_FALSE(std::isfinite(l(0, 0)));
  EXPECT_EQ(l(0, 4), 2.f);
  EXPECT_GE(removed, 3);
}

TEST(DisparityFilters, AdaptiveMeanKeepsEdges) {
  cv::Mat1f d(10, 20, 4.f);
  cv::Mat gray(10, 20, CV_8UC1, cv::Scalar(50));
  d.colRange(10, 20).setTo(20.f);
  gray.colRange(10, 20).setTo(200);
  d(5, 3) = 5.f;
  d(5, 4) = kInf;
  AdaptiveMeanFilter(d, gray, 3, 4, 2.f);
  EXPECT_EQ(d(2, 9), 4.f);   // the step is kept
  EXPECT_EQ(d(2, 10), 20.f);
  EXPECT_GT(d(5, 3), 4.f);   // bump smoothed...
  EXPECT_LT(d(5, 3), 5.f);
  EXPECT_FALSE(std::isfinite(d(5, 4)));  // ...holes kept
}

TEST(DisparityFilters, MedianRemovesImpulses) {
  cv::Mat1f d(5, 5, 3.f);
  d(2, 2) = 50.f;
  d(0, 0) = kInf;
  MedianFilterValid(d, 1);
  EXPECT_EQ(d(2, 2), 3.f);
  EXPECT_FALSE(std::isfinite(d(0, 0)));
}

TEST(DisparityFilters, EdgePreservingSmoothFollowsTheImage) {
  cv::Mat1f d(12, 12, 10.f);
  cv::Mat gray(12, 12, CV_8UC1, cv::Scalar(30));
  gray.colRange(6, 12).setTo(220);
  d.colRange(6, 12).setTo(30.f);
  d.col(5).setTo(30.f);  // disparity edge one pixel off the image edge
  EdgePreservingSmooth(d, gray, 2, 10, 2);
  for (int v = 0; v < 12; ++v) {
    EXPECT_EQ(d(v, 5), 10.f) << v;  // snapped to the image edge
    EXPECT_EQ(d(v, 6), 30.f);
  }
}

// A disparity map with slopes, steps, noise and holes, and a matching guide image.
std::pair<cv::Mat1f, cv::Mat> NoisyMap(cv::Size size, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> noise(-0.8f, 0.8f);
  cv::Mat1f d(size);
  cv::Mat gray(size, CV_8UC1);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      const bool front = (u / 13 + v / 9) % 3 == 0;
      d(v, u) = (front ? 30.f : 8.f + 0.07f * u) + noise(rng);
      if (rng() % 9 == 0) d(v, u) = kInf;
      if (rng() % 50 == 0) d(v, u) = float(rng() % 60);
      gray.at<uint8_t>(v, u) = static_cast<uint8_t>((front ? 180 : 60) + rng() % 40);
    }
  return {d, gray};
}

bool Same(const cv::Mat1f& a, const cv::Mat1f& b) { return std::memcmp(a.data, b.data, a.total() * sizeof(float)) == 0; }

// Every filter: identical output for scalar and vector kernels and any thread count.
TEST(DisparityFilters, KernelsAndThreadCountsGiveIdenticalResults) {
  const SimdLevel original = ActiveSimdLevel();
  for (cv::Size size : {cv::Size(61, 23), cv::Size(130, 47)}) {
    const auto [d0, gray] = NoisyMap(size, size.width);
    cv::Mat1f ref[4];
    for (int run = 0; run < 3; ++run) {
      SetSimdLevel(run == 0 ? SimdLevel::kScalar : original);
      const int threads = run == 2 ? 3 : 1;
      cv::Mat1f m[4] = {d0.clone(), d0.clone(), d0.clone(), d0.clone()};
      AdaptiveMeanFilter(m[0], gray, 3, 4, 2.f, threads);
      MedianFilterValid(m[1], 1, threads);
      EdgePreservingSmooth(m[2], gray, 3, 12, threads);
      cv::Mat1f r = d0.clone();
      LeftRightCheck(m[3], r, 2.f, threads);
      for (int k = 0; k < 4; ++k) {
        if (run == 0) ref[k] = m[k];
        else EXPECT_TRUE(Same(ref[k], m[k])) << "filter " << k << " run " << run << " size " << size.width;
      }
    }
    SetSimdLevel(original);
    // The smoothing changed something (the test exercises the weighted-median paths).
    EXPECT_FALSE(Same(ref[2], d0));
  }
}

// Small-segment removal (striped, parallel) against a plain flood fill.
TEST(DisparityFilters, SmallSegmentsMatchAFloodFillForAnyThreadCount) {
  for (cv::Size size : {cv::Size(37, 19), cv::Size(160, 90)}) {
    const auto [d0, gray] = NoisyMap(size, 7 + size.width);
    cv::Mat1f ref = d0.clone();
    {
      const int w = ref.cols, h = ref.rows;
      std::vector<int> seen(w * h, 0), stack, seg;
      for (int s0 = 0; s0 < w * h; ++s0) {
        if (seen[s0] || !std::isfinite(d0(s0 / w, s0 % w))) continue;
        seg.clear();
        stack.assign(1, s0);
        seen[s0] = 1;
        while (!stack.empty()) {
          const int p = stack.back();
          stack.pop_back();
          seg.push_back(p);
          const int x = p % w, y = p / w;
          const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
          for (const auto& q : nb) {
            if (q[0] < 0 || q[1] < 0 || q[0] >= w || q[1] >= h || seen[q[1] * w + q[0]]) continue;
            const float e = d0(q[1], q[0]);
            if (std::isfinite(e) && std::abs(e - d0(y, x)) <= 1.f) seen[q[1] * w + q[0]] = 1, stack.push_back(q[1] * w + q[0]);
          }
        }
        if (seg.size() < 30)
          for (int p : seg) ref(p / w, p % w) = kInf;
      }
    }
    for (int threads : {1, 2, 5}) {
      cv::Mat1f d = d0.clone();
      RemoveSmallSegments(d, 30, 1.f, threads);
      EXPECT_TRUE(Same(ref, d)) << threads << " threads, size " << size.width;
    }
  }
}

// The weighted median against a direct definition on small windows.
TEST(DisparityFilters, EdgePreservingSmoothIsTheWeightedMedian) {
  const auto [d0, gray] = NoisyMap({40, 20}, 5);
  cv::Mat1f d = d0.clone();
  const int r = 2;
  const double sigma = 12;
  EdgePreservingSmooth(d, gray, r, sigma, 1);
  for (int v = 0; v < d.rows; ++v)
    for (int u = 0; u < d.cols; ++u) {
      if (!std::isfinite(d0(v, u))) {
        EXPECT_FALSE(std::isfinite(d(v, u)));
        continue;
      }
      std::vector<std::pair<float, long>> vals;
      float lo = d0(v, u), hi = lo;
      long total = 0;
      for (int y = std::max(0, v - r); y <= std::min(d.rows - 1, v + r); ++y)
        for (int x = std::max(0, u - r); x <= std::min(d.cols - 1, u + r); ++x) {
          if (!std::isfinite(d0(y, x))) continue;
          const int di = std::abs(int(gray.at<uint8_t>(y, x)) - int(gray.at<uint8_t>(v, u)));
          const long wt = std::lround(65536.0 * std::exp(-(di * di) / (2 * sigma * sigma)));
          vals.emplace_back(d0(y, x), wt);
          total += wt;
          lo = std::min(lo, d0(y, x)), hi = std::max(hi, d0(y, x));
        }
      float expected = d0(v, u);
      if (hi - lo >= 1.f) {
        std::sort(vals.begin(), vals.end());
        long acc = 0;
        for (const auto& [e, wt] : vals)
          if ((acc += wt) * 2 >= total) {
            expected = e;
            break;
          }
      }
      EXPECT_EQ(d(v, u), expected) << u << "," << v;
    }
}

}  // namespace
}  // namespace vitrine::stereo
