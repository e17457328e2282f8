#include "vitrine/detect/anchor_free_decode.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vitrine/core/error.h"

namespace vitrine::detect {
namespace {

constexpr int kC = 80;

cv::Mat Tensor(int n, int ch, float fill = 0) {
  int shape[] = {1, n, ch};
  return cv::Mat(3, shape, CV_32F, cv::Scalar(fill));
}

// Logits whose softmax puts (almost) all mass on bin `b`.
void PeakBins(float* side, int bins, int b) {
  for (int i = 0; i < bins; ++i) side[i] = i == b ? 20.f : -20.f;
}

struct PicoHead {
  std::vector<cv::Mat> outs;  // cls for each stride, then dist for each stride (the export's order)
  std::vector<int> strides{8, 16, 32, 64};
  cv::Size input{64, 64};
  PicoHead() {
    std::vector<cv::Mat> dist;
    for (int s : strides) {
      outs.push_back(Tensor(GridCells(input, s), kC));
      dist.push_back(Tensor(GridCells(input, s), 32));
    }
    outs.insert(outs.end(), dist.begin(), dist.end());
  }
};

TEST(PicoDetDecode, IntegralDistancesAroundTheCellCentre) {
  PicoHead h;
  // Stride 16 grid is 4 x 4: cell (x 1, y 2), anchor point (24, 40); distances 1, 2, 3, 4 bins of 16 px.
  const int cell = 2 * 4 + 1;
  h.outs[1].ptr<float>(0, cell)[62] = 0.7f;  // chair
  float* d = h.outs[4 + 1].ptr<float>(0, cell);
  PeakBins(d, 8, 1), PeakBins(d + 8, 8, 2), PeakBins(d + 16, 8, 3), PeakBins(d + 24, 8, 4);
  auto c = DecodePicoDet(h.outs, h.input, h.strides, 7, 0.3f, kC, 1, 0);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].class_index, 62);
  EXPECT_FLOAT_EQ(c[0].score, 0.7f);
  EXPECT_NEAR(c[0].box.x, 24 - 16, 1e-3);
  EXPECT_NEAR(c[0].box.y, 40 - 32, 1e-3);
  EXPECT_NEAR(c[0].box.x + c[0].box.width, std::min(64.f, 24 + 48.f), 1e-3);  // clipped to the input
  EXPECT_NEAR(c[0].box.y + c[0].box.height, std::min(64.f, 40 + 64.f), 1e-3);
  // A uniform distribution has the mean bin 3.5.
  h.outs[1].ptr<float>(0, cell)[62] = 0;
  h.outs[0].ptr<float>(0, 0)[5] = 0.9f;  // stride 8, cell (0, 0), anchor (4, 4); dist logits 0 -> 3.5 bins = 28 px
  c = DecodePicoDet(h.outs, h.input, h.strides, 7, 0.3f, kC, 1, 0);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(c[0].box.x, 0, 1e-3);
  EXPECT_NEAR(c[0].box.x + c[0].box.width, 4 + 28, 1e-3);
  // Below the threshold: nothing.
  EXPECT_TRUE(DecodePicoDet(h.outs, h.input, h.strides, 7, 0.95f, kC, 1, 0).empty());
}

TEST(PicoDetDecode, OutputOrderDoesNotMatterAndNaNIsSkipped) {
  PicoHead h;
  h.outs[2].ptr<float>(0, 1)[0] = 0.8f;  // stride 32 (2 x 2 grid), cell 1
  h.outs[3].ptr<float>(0, 0)[1] = std::nanf("");
  h.outs[0].ptr<float>(0, 5)[2] = INFINITY;  // found by fuzz/anchor_free_fuzz: an infinite score was kept
  std::vector<cv::Mat> shuffled{h.outs[7], h.outs[2], h.outs[5], h.outs[0], h.outs[3], h.outs[6], h.outs[1], h.outs[4]};
  auto a = DecodePicoDet(h.outs, h.input, h.strides, 7, 0.3f, kC, 1, 0);
  auto b = DecodePicoDet(shuffled, h.input, h.strides, 7, 0.3f, kC, 1, 0);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(a[0].box, b[0].box);
  EXPECT_EQ(a[0].class_index, 0);
}

TEST(PicoDetDecode, ShapesThatFitNoHeadAreNamedErrors) {
  PicoHead h;
  try {
    DecodePicoDet(h.outs, h.input, h.strides, 7, 0.3f, 20, 1, 0, "m.onnx");  // wrong class count
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("m.onnx"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("class scores"), std::string::npos);
  }
  EXPECT_THROW(DecodePicoDet(h.outs, {96, 96}, h.strides, 7, 0.3f, kC, 1, 0), InputError);  // wrong input size
  EXPECT_THROW(DecodePicoDet({h.outs.begin(), h.outs.begin() + 6}, h.input, h.strides, 7, 0.3f, kC, 1, 0), InputError);
  EXPECT_THROW(DecodePicoDet(h.outs, h.input, h.strides, 9, 0.3f, kC, 1, 0), InputError);  // 40 distance channels
  EXPECT_THROW(DecodePicoDet(h.outs, h.input, {}, 7, 0.3f, kC, 1, 0), InputError);
}

TEST(YoloXDecode, GridOffsetsExpSizesAndObjectness) {
  const cv::Size in(64, 64);
  const std::vector<int> strides{8, 16, 32};
  const int n = GridCells(in, 8) + GridCells(in, 16) + GridCells(in, 32);
  ASSERT_EQ(n, 64 + 16 + 4);
  cv::Mat out = Tensor(n, 5 + kC);
  // Stride 16 block starts at row 64; cell (x 2, y 1) = row 64 + 6.
  float* o = out.ptr<float>(0, 64 + 6);
  o[0] = 0.5f, o[1] = 0.25f, o[2] = std::log(2.f), o[3] = 0, o[4] = 0.9f, o[5 + 72] = 0.5f;
  // Low objectness elsewhere, high class score: score = obj * cls stays low.
  float* q = out.ptr<float>(0, 3);
  q[4] = 0.2f, q[5 + 1] = 1.0f;
  auto c = DecodeYoloX(out, in, strides, 0.3f, kC, 1, 0);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].class_index, 72);
  EXPECT_NEAR(c[0].score, 0.45f, 1e-6);
  // Centre (2.5 * 16, 1.25 * 16) = (40, 20); size (32, 16).
  EXPECT_NEAR(c[0].box.x, 24, 1e-3);
  EXPECT_NEAR(c[0].box.y, 12, 1e-3);
  EXPECT_NEAR(c[0].box.width, 32, 1e-3);
  EXPECT_NEAR(c[0].box.height, 16, 1e-3);
  // Huge logits do not give infinite boxes.
  o[2] = 1e30f;
  c = DecodeYoloX(out, in, strides, 0.3f, kC, 1, 0);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_LE(c[0].box.x + c[0].box.width, 64.f);
}

TEST(YoloXDecode, WrongShapesAreNamedErrors) {
  const cv::Size in(64, 64);
  cv::Mat out = Tensor(84, 5 + kC);
  EXPECT_THROW(DecodeYoloX(out, {96, 96}, {8, 16, 32}, 0.3f, kC, 1, 0), InputError);
  EXPECT_THROW(DecodeYoloX(out, in, {8, 16, 32}, 0.3f, 20, 1, 0), InputError);
  EXPECT_THROW(DecodeYoloX(out, in, {8, 16}, 0.3f, kC, 1, 0), InputError);
  try {
    DecodeYoloX(out, in, {8, 16, 32}, 0.3f, 20, 1, 0, "y.onnx");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("y.onnx"), std::string::npos);
  }
}

TEST(InputTransform, TopLeftLetterboxPadsRightAndBottom) {
  const auto t = InputTransform::LetterboxTopLeft({640, 480}, {416, 416});
  EXPECT_DOUBLE_EQ(t.pad_x, 0);
  EXPECT_DOUBLE_EQ(t.pad_y, 0);
  EXPECT_DOUBLE_EQ(t.scale_x, 0.65);
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::Mat in = ApplyInputTransform(img, t);
  ASSERT_EQ(in.size(), cv::Size(416, 416));
  EXPECT_EQ(in.at<cv::Vec3b>(0, 0), cv::Vec3b(10, 20, 30));
  EXPECT_EQ(in.at<cv::Vec3b>(415, 0), cv::Vec3b(114, 114, 114));  // below the 312-row image
  const cv::Rect2f back = t.ToImage(cv::Rect2f(65, 65, 130, 65));
  EXPECT_NEAR(back.x, 100, 1e-3);
  EXPECT_NEAR(back.width, 200, 1e-3);
  EXPECT_NEAR(back.height, 100, 1e-3);
}

}  // namespace
}  // namespace vitrine::detect
