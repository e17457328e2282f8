#include "vitrine/stereo/opencv_matchers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::stereo {
namespace {

// Right image: smoothed random texture. Left image: the right one moved right
// by `shift` pixels, so the true disparity is `shift` everywhere it is defined.
void MakeShiftedPair(int width, int height, int shift, cv::Mat& left, cv::Mat& right) {
  cv::RNG rng(1234);
  cv::Mat noise(height, width + shift, CV_8UC1);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(3, 3), 0.8);
  right = noise(cv::Rect(shift, 0, width, height)).clone();
  left = noise(cv::Rect(0, 0, width, height)).clone();
  // left(x) = noise(x) = right(x - shift) since right(x') = noise(x' + shift).
}

// Over the interior (from column from_col, 8 rows off top and bottom where the
// block matchers' windows do not fit).
double FractionNear(const cv::Mat& disp, float expected, float tol, int from_col) {
  int near = 0, total = 0;
  for (int r = 8; r < disp.rows - 8; ++r) {
    for (int c = from_col; c < disp.cols; ++c) {
      ++total;
      const float d = disp.at<float>(r, c);
      if (std::isfinite(d) && std::abs(d - expected) <= tol) ++near;
    }
  }
  return total ? static_cast<double>(near) / total : 0.0;
}

TEST(OpenCvMatchers, NumDisparitiesRoundsUpTo16) {
  EXPECT_EQ(OpenCvNumDisparities(1), 16);
  EXPECT_EQ(OpenCvNumDisparities(16), 16);
  EXPECT_EQ(OpenCvNumDisparities(17), 32);
  EXPECT_EQ(OpenCvNumDisparities(60), 64);
  EXPECT_EQ(OpenCvNumDisparities(112), 112);
}

TEST(OpenCvMatchers, FixedPointConversionMarksInvalidAndBorder) {
  cv::Mat fixed = (cv::Mat_<short>(1, 5) << 16, -16, 8, 160, 0);
  const cv::Mat d = OpenCvDisparityToFloat(fixed, 0, 1);
  EXPECT_TRUE(std::isinf(d.at<float>(0, 0)));  // border column
  EXPECT_TRUE(std::isinf(d.at<float>(0, 1)));  // OpenCV's invalid value
  EXPECT_FLOAT_EQ(d.at<float>(0, 2), 0.5f);
  EXPECT_FLOAT_EQ(d.at<float>(0, 3), 10.0f);
  EXPECT_FLOAT_EQ(d.at<float>(0, 4), 0.0f);
  // With a minimum disparity of 2, OpenCV's invalid is (2 - 1) * 16 = 16.
  const cv::Mat d2 = OpenCvDisparityToFloat(fixed, 2, 0);
  EXPECT_TRUE(std::isinf(d2.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(d2.at<float>(0, 3), 10.0f);
}

class MatcherShiftTest : public ::testing::TestWithParam<int> {};

TEST_P(MatcherShiftTest, RecoversConstantShiftWithVitrineSignConvention) {
  constexpr int kShift = 7;
  cv::Mat left, right;
  MakeShiftedPair(160, 80, kShift, left, right);
  cv::Mat disp;
  int border = 0;
  if (GetParam() == 2) {
    BmOptions o;
    o.max_disp = 20;
    disp = ComputeBmDisparity(left, right, o);
    border = OpenCvNumDisparities(o.max_disp) - 1 + o.block_size / 2;
  } else {
    SgbmOptions o;
    o.max_disp = 20;
    o.mode = GetParam() == 1 ? SgbmOptions::Mode::kThreeWay : SgbmOptions::Mode::kSgbm;
    disp = ComputeSgbmDisparity(left, right, o);
    border = OpenCvNumDisparities(o.max_disp);
  }
  ASSERT_EQ(disp.type(), CV_32FC1);
  ASSERT_EQ(disp.size(), left.size());
  for (int r = 0; r < disp.rows; ++r) {
    for (int c = 0; c < border; ++c) {
      ASSERT_TRUE(std::isinf(disp.at<float>(r, c))) << "border " << r << "," << c;
    }
  }
  EXPECT_GT(FractionNear(disp, kShift, 0.5f, border + 4), 0.9);
  // No negative or NaN values leak through.
  for (int r = 0; r < disp.rows; ++r) {
    for (int c = 0; c < disp.cols; ++c) {
      const float d = disp.at<float>(r, c);
      ASSERT_FALSE(std::isnan(d));
      if (std::isfinite(d)) {
        ASSERT_GE(d, 0.0f);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllMatchers, MatcherShiftTest, ::testing::Values(0, 1, 2));

TEST(OpenCvMatchers, GreyConversionMatchesImreadGrayscale) {
  // The baseline harness read PNGs with IMREAD_GRAYSCALE; our colour path must agree bit for bit.
  const std::string path = vitrine::testing::SharedData("stereo/tsukuba/left.png").string();
  const cv::Mat colour = cv::imread(path, cv::IMREAD_COLOR);
  const cv::Mat grey = cv::imread(path, cv::IMREAD_GRAYSCALE);
  const cv::Mat ours = BgrToGrayLikeImread(colour);
  ASSERT_EQ(ours.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(ours != grey), 0);
  cv::Mat bgra;
  cv::cvtColor(colour, bgra, cv::COLOR_BGR2BGRA);
  EXPECT_EQ(cv::countNonZero(BgrToGrayLikeImread(bgra) != grey), 0);
  // Grey pixels pass through unchanged.
  cv::Mat flat(2, 2, CV_8UC3, cv::Scalar(77, 77, 77));
  EXPECT_EQ(cv::countNonZero(BgrToGrayLikeImread(flat) != 77), 0);
  EXPECT_THROW(BgrToGrayLikeImread(grey), Error);
}

TEST(OpenCvMatchers, ColourInputMatchesGreyInput) {
  cv::Mat left, right;
  MakeShiftedPair(120, 60, 5, left, right);
  cv::Mat lc, rc;
  cv::cvtColor(left, lc, cv::COLOR_GRAY2BGR);
  cv::cvtColor(right, rc, cv::COLOR_GRAY2BGR);
  SgbmOptions o;
  o.max_disp = 16;
  const cv::Mat a = ComputeSgbmDisparity(left, right, o);
  const cv::Mat b = ComputeSgbmDisparity(lc, rc, o);
  cv::Mat same = (a == b) | ((a != a) & (b != b));
  EXPECT_EQ(cv::countNonZero(same), a.rows * a.cols);
}

TEST(OpenCvMatchers, ImageNarrowerThanSearchRangeGivesNoEstimates) {
  cv::Mat left, right;
  MakeShiftedPair(40, 30, 3, left, right);
  SgbmOptions o;
  o.max_disp = 64;
  const cv::Mat d = ComputeSgbmDisparity(left, right, o);
  ASSERT_EQ(d.size(), left.size());
  EXPECT_EQ(cv::countNonZero(d != std::numeric_limits<float>::infinity()), 0);
}

TEST(OpenCvMatchers, RejectsBadInput) {
  cv::Mat a(50, 100, CV_8UC1, cv::Scalar(10)), b(50, 90, CV_8UC1, cv::Scalar(10));
  EXPECT_THROW(ComputeSgbmDisparity(a, b, {}), InputError);
  EXPECT_THROW(ComputeBmDisparity(a, b, {}), InputError);
  EXPECT_THROW(ComputeSgbmDisparity(cv::Mat(), a, {}), InputError);
  cv::Mat f(50, 100, CV_32FC1, cv::Scalar(1));
  EXPECT_THROW(ComputeSgbmDisparity(f, f, {}), InputError);
}

TEST(OpenCvMatchers, OptionsCheck) {
  SgbmOptions s;
  EXPECT_NO_THROW(s.Check());
  EXPECT_EQ(s.EffectiveP1(), 200);
  EXPECT_EQ(s.EffectiveP2(), 800);
  s.block_size = 4;
  EXPECT_THROW(s.Check(), OptionsError);
  s = {};
  s.p1 = 900;  // > P2 default
  EXPECT_THROW(s.Check(), OptionsError);
  s = {};
  s.max_disp = 0;
  EXPECT_THROW(s.Check(), OptionsError);
  BmOptions b;
  EXPECT_NO_THROW(b.Check());
  b.block_size = 3;
  EXPECT_THROW(b.Check(), OptionsError);
  b = {};
  b.pre_filter_cap = 0;
  EXPECT_THROW(b.Check(), OptionsError);
}

}  // namespace
}  // namespace vitrine::stereo
