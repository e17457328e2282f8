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

// Every byte against a direct evaluation of the definition (replicated borders, Sobel
// 3x3, the sampling pattern), for widths that exercise the vector blocks and their tails.
TEST(Descriptor, EveryByteMatchesTheDefinition) {
  constexpr int kDu[9][2] = {{0, -2}, {-2, 0}, {0, 0}, {2, 0}, {0, 2}, {-1, -1}, {1, -1}, {-1, 1}, {1, 1}};
  constexpr int kDv[7][2] = {{0, -2}, {-2, 0}, {0, 0}, {2, 0}, {0, 2}, {0, -1}, {0, 1}};
  for (int width : {16, 37, 53}) {
    const cv::Mat img = testing::MakeTexture({width, 11}, width, 0.0);
    const double scale = 0.7;
    const DescriptorImage d = ComputeDescriptors(img, 2, scale);
    auto px = [&](int x, int y) {
      return int(img.at<uint8_t>(std::clamp(y, 0, img.rows - 1), std::clamp(x, 0, img.cols - 1)));
    };
    auto sobel = [&](int x, int y, bool horizontal) {
      x = std::clamp(x, 0, img.cols - 1), y = std::clamp(y, 0, img.rows - 1);
      const int g = horizontal ? (px(x + 1, y - 1) - px(x - 1, y - 1)) + 2 * (px(x + 1, y) - px(x - 1, y)) + (px(x + 1, y + 1) - px(x - 1, y + 1))
                               : (px(x - 1, y + 1) + 2 * px(x, y + 1) + px(x + 1, y + 1)) - (px(x - 1, y - 1) + 2 * px(x, y - 1) + px(x + 1, y - 1));
      return std::clamp(static_cast<int>(std::lrint(128 + scale * g)), 0, 255);
    };
    for (int v = 0; v < img.rows; ++v)
      for (int u = 0; u < img.cols; ++u) {
        for (int k = 0; k < 9; ++k) ASSERT_EQ(d.at(u, v)[k], sobel(u + kDu[k][0], v + kDu[k][1], true)) << u << "," << v << " " << k;
        for (int k = 0; k < 7; ++k) ASSERT_EQ(d.at(u, v)[9 + k], sobel(u + kDv[k][0], v + kDv[k][1], false)) << u << "," << v;
      }
  }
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
