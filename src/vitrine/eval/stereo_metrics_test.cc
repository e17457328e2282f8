#include "vitrine/eval/stereo_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "vitrine/core/error.h"

namespace vitrine::eval {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

cv::Mat Constant(int rows, int cols, float v) { return cv::Mat(rows, cols, CV_32FC1, cv::Scalar(v)); }

TEST(StereoMetrics, ExactEstimateHasNoError) {
  cv::Mat gt = Constant(4, 5, 10.0f);
  gt.at<float>(1, 2) = 3.25f;
  const StereoMetrics m = ComputeStereoMetrics(gt.clone(), gt);
  for (double b : m.bad_pct) EXPECT_DOUBLE_EQ(b, 0.0);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 0.0);
  EXPECT_DOUBLE_EQ(m.rms_px, 0.0);
  EXPECT_DOUBLE_EQ(m.d1_pct, 0.0);
  EXPECT_DOUBLE_EQ(m.density_pct, 100.0);
  EXPECT_EQ(m.mask_pixels, 20);
  EXPECT_EQ(m.mask_estimated, 20);
}

TEST(StereoMetrics, ConstantShiftCrossesThresholdsStrictly) {
  const cv::Mat gt = Constant(3, 4, 20.0f);
  // Error 1.5 px: above 0.5 and 1, not above 2 or 3.
  StereoMetrics m = ComputeStereoMetrics(gt + 1.5f, gt);
  EXPECT_DOUBLE_EQ(m.Bad(0.5), 100.0);
  EXPECT_DOUBLE_EQ(m.Bad(1.0), 100.0);
  EXPECT_DOUBLE_EQ(m.Bad(2.0), 0.0);
  EXPECT_DOUBLE_EQ(m.Bad(3.0), 0.0);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 1.5);
  EXPECT_DOUBLE_EQ(m.rms_px, 1.5);
  EXPECT_DOUBLE_EQ(m.d1_pct, 0.0);
  // Error exactly at a threshold is not bad (|d - gt| > t).
  m = ComputeStereoMetrics(gt - 2.0f, gt);
  EXPECT_DOUBLE_EQ(m.Bad(1.0), 100.0);
  EXPECT_DOUBLE_EQ(m.Bad(2.0), 0.0);
  EXPECT_THROW(m.Bad(1.5), Error);
}

TEST(StereoMetrics, MissingEstimatesCountAsBadButNotInAverage) {
  const cv::Mat gt = Constant(4, 4, 10.0f);
  cv::Mat d = gt.clone();
  d.at<float>(0, 0) = kInf;
  d.at<float>(1, 1) = std::numeric_limits<float>::quiet_NaN();
  d.at<float>(2, 2) = kInf;
  d.at<float>(3, 3) = 12.0f;  // the one real error, 2 px
  const StereoMetrics m = ComputeStereoMetrics(d, gt);
  EXPECT_DOUBLE_EQ(m.Bad(0.5), 100.0 * 4 / 16);
  EXPECT_DOUBLE_EQ(m.Bad(1.0), 100.0 * 4 / 16);
  EXPECT_DOUBLE_EQ(m.Bad(2.0), 100.0 * 3 / 16);
  EXPECT_DOUBLE_EQ(m.Bad(3.0), 100.0 * 3 / 16);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 2.0 / 13);
  EXPECT_DOUBLE_EQ(m.rms_px, std::sqrt(4.0 / 13));
  EXPECT_DOUBLE_EQ(m.d1_pct, 100.0 * 3 / 16);
  EXPECT_DOUBLE_EQ(m.density_pct, 100.0 * 13 / 16);
  EXPECT_EQ(m.mask_estimated, 13);
}

TEST(StereoMetrics, RmsWeighsLargeErrors) {
  cv::Mat gt = Constant(1, 2, 5.0f);
  cv::Mat d = (cv::Mat_<float>(1, 2) << 5.0f, 7.0f);
  const StereoMetrics m = ComputeStereoMetrics(d, gt);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 1.0);
  EXPECT_DOUBLE_EQ(m.rms_px, std::sqrt(2.0));
}

TEST(StereoMetrics, KittiD1NeedsBothAbsoluteAndRelativeError) {
  const cv::Mat gt = (cv::Mat_<float>(1, 4) << 100.0f, 100.0f, 10.0f, 10.0f);
  const cv::Mat d = (cv::Mat_<float>(1, 4) << 104.0f, 106.0f, 13.5f, 12.5f);
  // 4 > 3 but < 5 % of 100: good. 6 > 5: bad. 3.5 > 3 and > 0.5: bad. 2.5 < 3: good.
  const StereoMetrics m = ComputeStereoMetrics(d, gt);
  EXPECT_DOUBLE_EQ(m.d1_pct, 50.0);
  EXPECT_DOUBLE_EQ(m.Bad(3.0), 75.0);
}

TEST(StereoMetrics, MaskAndGtValidityChooseThePixels) {
  cv::Mat gt = Constant(2, 4, 8.0f);
  gt.at<float>(0, 0) = kInf;                  // no GT: never evaluated
  cv::Mat d = gt.clone();
  d.at<float>(0, 0) = 50.0f;                  // estimate where there is no GT: counts for density only
  d.at<float>(0, 1) = 30.0f;                  // large error, masked out below
  d.at<float>(1, 3) = kInf;                   // missing, inside the mask
  cv::Mat mask = (gt == gt) & (gt != kInf);   // 7 pixels
  mask.at<uchar>(0, 1) = 0;                   // 6 pixels
  const StereoMetrics m = ComputeStereoMetrics(d, gt, mask);
  EXPECT_EQ(m.mask_pixels, 6);
  EXPECT_DOUBLE_EQ(m.Bad(3.0), 100.0 / 6);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 0.0);
  EXPECT_DOUBLE_EQ(m.density_pct, 100.0 * 7 / 8);
  // Without a mask every pixel with GT counts: the 22 px error now shows.
  const StereoMetrics all = ComputeStereoMetrics(d, gt);
  EXPECT_EQ(all.mask_pixels, 7);
  EXPECT_DOUBLE_EQ(all.Bad(3.0), 200.0 / 7);
  EXPECT_DOUBLE_EQ(all.avg_err_px, 22.0 / 6);
  // A mask that claims a pixel without GT is a caller bug.
  cv::Mat bad_mask(2, 4, CV_8UC1, cv::Scalar(255));
  EXPECT_THROW(ComputeStereoMetrics(d, gt, bad_mask), Error);
}

TEST(StereoMetrics, NoPixelToEvaluateGivesNaN) {
  const cv::Mat gt = Constant(2, 2, kInf);
  const StereoMetrics m = ComputeStereoMetrics(Constant(2, 2, 1.0f), gt);
  EXPECT_TRUE(std::isnan(m.Bad(2.0)));
  EXPECT_TRUE(std::isnan(m.avg_err_px));
  EXPECT_DOUBLE_EQ(m.density_pct, 100.0);
}

TEST(StereoMetrics, RejectsWrongTypesAndSizes) {
  const cv::Mat gt = Constant(2, 2, 1.0f);
  EXPECT_THROW(ComputeStereoMetrics(Constant(2, 3, 1.0f), gt), Error);
  EXPECT_THROW(ComputeStereoMetrics(cv::Mat(2, 2, CV_16SC1, cv::Scalar(1)), gt), Error);
  EXPECT_THROW(ComputeStereoMetrics(gt, gt, cv::Mat(2, 2, CV_32FC1, cv::Scalar(1))), Error);
  StereoMetricsOptions o;
  o.d1_rel = -1;
  EXPECT_THROW(ComputeStereoMetrics(gt, gt, cv::Mat(), o), OptionsError);
}

TEST(StereoMetrics, MeanAveragesScenesAndSkipsNaN) {
  StereoMetrics a, b, c;
  a.bad_pct = {10, 8, 6, 4};
  b.bad_pct = {20, 12, 10, 8};
  a.avg_err_px = 1.0;
  b.avg_err_px = 3.0;
  a.density_pct = 90;
  b.density_pct = 70;
  a.mask_pixels = 100;
  b.mask_pixels = 50;
  c.bad_pct = {NAN, NAN, NAN, NAN};
  c.avg_err_px = NAN;
  c.rms_px = NAN;
  c.d1_pct = NAN;
  c.density_pct = 80;
  const StereoMetrics m = MeanStereoMetrics({a, b, c});
  EXPECT_DOUBLE_EQ(m.Bad(0.5), 15.0);
  EXPECT_DOUBLE_EQ(m.Bad(3.0), 6.0);
  EXPECT_DOUBLE_EQ(m.avg_err_px, 2.0);
  EXPECT_DOUBLE_EQ(m.density_pct, 80.0);
  EXPECT_EQ(m.mask_pixels, 150);
  EXPECT_TRUE(std::isnan(MeanStereoMetrics({}).avg_err_px));
}

}  // namespace
}  // namespace vitrine::eval
