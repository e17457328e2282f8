#include "vitrine/stereo/disparity_filters.h"

#include <gtest/gtest.h>

#include <limits>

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

}  // namespace
}  // namespace vitrine::stereo
