#include "vitrine/stereo/msrcr.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/stereo/s_elas_testing.h"

namespace vitrine::stereo {
namespace {

TEST(Msrcr, RemovesAnIlluminationGradient) {
  const cv::Mat tex = testing::MakeTexture({200, 100}, 4, 2.0);
  cv::Mat lit(tex.size(), CV_8UC1);
  for (int v = 0; v < tex.rows; ++v)
    for (int u = 0; u < tex.cols; ++u)
      lit.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(tex.at<uint8_t>(v, u) * (0.15 + 0.85 * u / 199.0));
  MsrcrOptions o;
  o.sigmas = {10, 40};
  const cv::Mat out = Msrcr(lit, o);
  ASSERT_EQ(out.type(), CV_8UC1);
  // Local contrast of the dark and the bright end are much closer after MSRCR.
  auto stddev = [](const cv::Mat& m) {
    cv::Scalar mean, sd;
    cv::meanStdDev(m, mean, sd);
    return sd[0];
  };
  const double before = stddev(lit.colRange(0, 40)) / stddev(lit.colRange(160, 200));
  const double after = stddev(out.colRange(0, 40)) / stddev(out.colRange(160, 200));
  EXPECT_LT(before, 0.4);
  EXPECT_GT(after, 0.6);
}

TEST(Msrcr, ColourImageKeepsTypeAndRange) {
  cv::Mat bgr;
  cv::merge(std::vector<cv::Mat>{testing::MakeTexture({64, 48}, 1), testing::MakeTexture({64, 48}, 2),
                                 testing::MakeTexture({64, 48}, 3)},
            bgr);
  const cv::Mat out = Msrcr(bgr);
  EXPECT_EQ(out.type(), CV_8UC3);
  double lo, hi;
  cv::minMaxLoc(out.reshape(1), &lo, &hi);
  EXPECT_EQ(lo, 0);
  EXPECT_EQ(hi, 255);
}

TEST(Msrcr, RejectsBadInput) {
  EXPECT_THROW(Msrcr(cv::Mat()), InputError);
  EXPECT_THROW(Msrcr(cv::Mat(10, 10, CV_32F)), InputError);
  MsrcrOptions o;
  o.sigmas.clear();
  EXPECT_THROW(Msrcr(cv::Mat(10, 10, CV_8U, cv::Scalar(1)), o), OptionsError);
}

}  // namespace
}  // namespace vitrine::stereo
