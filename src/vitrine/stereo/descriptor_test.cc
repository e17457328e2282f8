#include "vitrine/stereo/descriptor.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"
#include "vitrine/stereo/s_elas_testing.h"

namespace vitrine::stereo {
namespace {

TEST(Descriptor, FlatImageHasNoTexture) {
  cv::Mat flat(20, 30, CV_8UC1, cv::Scalar(77));
  const DescriptorImage d = ComputeDescriptors(flat);
  for (int v = 0; v < 20; ++v)
    for (int u = 0; u < 30; ++u) {
      EXPECT_EQ(d.Texture(u, v), 0);
      for (int k = 0; k < kDescriptorBytes; ++k) ASSERT_EQ(d.at(u, v)[k], 128);
    }
}

TEST(Descriptor, VerticalEdgeGivesHorizontalGradient) {
  cv::Mat img(20, 20, CV_8UC1, cv::Scalar(0));
  img.colRange(10, 20).setTo(100);
  const DescriptorImage d = ComputeDescriptors(img, 1, 0.5);
  // Byte 2 is du at the centre: Sobel 3x3 of a 100 step is 400 -> 128 + 200 saturates at 255.
  EXPECT_EQ(d.at(10, 10)[2], 255);
  EXPECT_EQ(d.at(3, 10)[2], 128);
  EXPECT_EQ(d.at(10, 10)[9 + 2], 128);  // dv at the centre
  EXPECT_GT(d.Texture(10, 10), 0);
}

TEST(Descriptor, ShiftedImageMatchesExactly) {
  const cv::Mat t = testing::MakeTexture({64, 32}, 3);
  cv::Mat shifted(t.size(), t.type());
  const int s = 5;
  for (int v = 0; v < t.rows; ++v)
    for (int u = 0; u < t.cols; ++u) shifted.at<uint8_t>(v, u) = t.at<uint8_t>(v, std::max(0, u - s));
  const DescriptorImage a = ComputeDescriptors(shifted), b = ComputeDescriptors(t);
  for (int v = 0; v < t.rows; ++v)
    for (int u = s + 3; u < t.cols - 3; ++u) ASSERT_EQ(DescriptorSad(a.at(u, v), b.at(u - s, v)), 0) << u << "," << v;
}

TEST(Descriptor, SadKernelsAgree) {
  const cv::Mat t = testing::MakeTexture({80, 8}, 5, 0);
  const DescriptorImage d = ComputeDescriptors(t);
  const SimdLevel original = ActiveSimdLevel();
  std::vector<std::vector<int32_t>> results;
  for (SimdLevel level : {SimdLevel::kScalar, SimdLevel::kSse2, SimdLevel::kAvx2}) {
    SetSimdLevel(level);
    for (int step : {1, -1}) {
      std::vector<int32_t> out(37);
      const uint8_t* first = step > 0 ? d.at(20, 4) : d.at(70, 4);
      DescriptorSadRun(d.at(40, 3), first, step, 37, out.data());
      for (int i = 0; i < 37; ++i) ASSERT_EQ(out[i], DescriptorSad(d.at(40, 3), first + i * step * kDescriptorBytes));
      results.push_back(out);
    }
  }
  SetSimdLevel(original);
  for (size_t i = 2; i < results.size(); ++i) EXPECT_EQ(results[i], results[i % 2]);
}

TEST(Descriptor, RejectsBadInput) {
  EXPECT_THROW(ComputeDescriptors(cv::Mat()), InputError);
  EXPECT_THROW(ComputeDescriptors(cv::Mat(10, 10, CV_32F)), InputError);
}

}  // namespace
}  // namespace vitrine::stereo
