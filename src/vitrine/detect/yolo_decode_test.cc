#include "vitrine/detect/yolo_decode.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"

namespace vitrine::detect {
namespace {

constexpr int kC = 80;

TEST(YoloDecode, DetectsLayoutFromShape) {
  cv::Mat darknet(1200, 5 + kC, CV_32F, cv::Scalar(0));
  int v5[] = {1, 25200, 5 + kC};
  int v8[] = {1, 4 + kC, 8400};
  EXPECT_EQ(DetectLayout(darknet, kC), OutputLayout::kDarknet);
  EXPECT_EQ(DetectLayout(cv::Mat(3, v5, CV_32F), kC), OutputLayout::kYoloV5);
  EXPECT_EQ(DetectLayout(cv::Mat(3, v8, CV_32F), kC), OutputLayout::kYoloV8);
  EXPECT_EQ(DetectLayout(cv::Mat(3, v5, CV_32F), 0), OutputLayout::kYoloV5);
  EXPECT_EQ(DetectLayout(cv::Mat(3, v8, CV_32F), 0), OutputLayout::kYoloV8);
  EXPECT_EQ(DetectLayout(cv::Mat(10, 7, CV_32F), kC), OutputLayout::kYoloEndToEnd);
  int bad[] = {1, 3, 20, 20, 85};
  EXPECT_THROW(DetectLayout(cv::Mat(5, bad, CV_32F), kC), InputError);
  int wrong_c[] = {1, 25200, 25};
  EXPECT_THROW(DetectLayout(cv::Mat(3, wrong_c, CV_32F), kC), InputError);
}

TEST(YoloDecode, DarknetRowsAreNormalisedAndPerBatch) {
  // Two images stacked in rows (3 rows each); class scores already include objectness.
  cv::Mat out(6, 5 + kC, CV_32F, cv::Scalar(0));
  auto set = [&](int r, float cx, float cy, float w, float h, int cls, float score) {
    float* p = out.ptr<float>(r);
    p[0] = cx, p[1] = cy, p[2] = w, p[3] = h, p[4] = 0.9f, p[5 + cls] = score;
  };
  set(0, 0.5f, 0.5f, 0.2f, 0.4f, 62, 0.15f);  // below the old 0.2 cut, must survive
  set(1, 0.1f, 0.1f, 0.1f, 0.1f, 3, 0.01f);   // below our threshold
  set(4, 0.25f, 0.75f, 0.5f, 0.5f, 0, 0.9f);
  auto a = DecodeOutput(out, OutputLayout::kDarknet, {320, 320}, 0.05f, kC, 2, 0);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0].class_index, 62);
  EXPECT_FLOAT_EQ(a[0].score, 0.15f);
  EXPECT_FLOAT_EQ(a[0].box.x, 160 - 32);
  EXPECT_FLOAT_EQ(a[0].box.y, 160 - 64);
  EXPECT_FLOAT_EQ(a[0].box.width, 64);
  EXPECT_FLOAT_EQ(a[0].box.height, 128);
  auto b = DecodeOutput(out, OutputLayout::kDarknet, {320, 320}, 0.05f, kC, 2, 1);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].class_index, 0);
  EXPECT_FLOAT_EQ(b[0].box.x, 0);
  EXPECT_FLOAT_EQ(b[0].box.y, 160);
  EXPECT_THROW(DecodeOutput(out, OutputLayout::kDarknet, {320, 320}, 0.05f, kC, 4, 0), InputError);
  // OpenCV returns [B, rows, 5 + C] for a batch: same rows, same result.
  int shape3[] = {2, 3, 5 + kC};
  cv::Mat out3(3, shape3, CV_32F, out.data);
  auto b3 = DecodeOutput(out3, OutputLayout::kDarknet, {320, 320}, 0.05f, kC, 2, 1);
  ASSERT_EQ(b3.size(), 1u);
  EXPECT_FLOAT_EQ(b3[0].box.y, 160);
  EXPECT_THROW(DecodeOutput(out3, OutputLayout::kDarknet, {320, 320}, 0.05f, kC, 3, 0), InputError);
}

TEST(YoloDecode, V5MultipliesObjectnessAndUsesPixels) {
  int shape[] = {2, 4, 5 + kC};
  cv::Mat out(3, shape, CV_32F, cv::Scalar(0));
  auto row = [&](int b, int r) { return out.ptr<float>(b, r); };
  float* p = row(1, 2);
  p[0] = 320, p[1] = 240, p[2] = 100, p[3] = 50, p[4] = 0.8f, p[5 + 72] = 0.5f, p[5 + 73] = 0.9f;
  float* q = row(1, 0);
  q[0] = 10, q[1] = 10, q[2] = 4, q[3] = 4, q[4] = 0.3f, q[5] = 0.5f;  // 0.15 < 0.25
  float* z = row(0, 1);
  z[0] = 100, z[1] = 100, z[2] = 20, z[3] = 30, z[4] = 1.0f, z[5 + 1] = 0.6f;
  auto c = DecodeOutput(out, OutputLayout::kAuto, {640, 640}, 0.25f, kC, 2, 1);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].class_index, 73);
  EXPECT_NEAR(c[0].score, 0.72f, 1e-6);
  EXPECT_FLOAT_EQ(c[0].box.x, 270);
  EXPECT_FLOAT_EQ(c[0].box.y, 215);
  EXPECT_FLOAT_EQ(c[0].box.width, 100);
  auto d = DecodeOutput(out, OutputLayout::kYoloV5, {640, 640}, 0.25f, kC, 2, 0);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].class_index, 1);
  EXPECT_THROW(DecodeOutput(out, OutputLayout::kYoloV5, {640, 640}, 0.25f, kC, 1, 0), InputError);
}

TEST(YoloDecode, V8IsChannelsFirstWithoutObjectness) {
  const int N = 6;
  int shape[] = {1, 4 + kC, N};
  cv::Mat out(3, shape, CV_32F, cv::Scalar(0));
  auto at = [&](int ch, int i) -> float& { return out.ptr<float>(0, ch)[i]; };
  at(0, 3) = 200, at(1, 3) = 100, at(2, 3) = 40, at(3, 3) = 60, at(4 + 56, 3) = 0.4f, at(4 + 57, 3) = 0.3f;
  at(0, 5) = 50, at(1, 5) = 50, at(2, 5) = 10, at(3, 5) = 10, at(4 + 2, 5) = 0.1f;
  auto c = DecodeOutput(out, OutputLayout::kAuto, {640, 640}, 0.25f, kC);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].class_index, 56);
  EXPECT_FLOAT_EQ(c[0].score, 0.4f);
  EXPECT_FLOAT_EQ(c[0].box.x, 180);
  EXPECT_FLOAT_EQ(c[0].box.y, 70);
  EXPECT_FLOAT_EQ(c[0].box.height, 60);
}

TEST(YoloDecode, EndToEndRowsAreCorners) {
  cv::Mat out = (cv::Mat_<float>(3, 7) << 0, 10, 20, 110, 70, 62, 0.8,  //
                 1, 0, 0, 5, 5, 1, 0.9,                                  //
                 0, 0, 0, 5, 5, 1, 0.1);
  auto c = DecodeOutput(out, OutputLayout::kYoloEndToEnd, {640, 640}, 0.25f, kC, 2, 0);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].class_index, 62);
  EXPECT_FLOAT_EQ(c[0].box.width, 100);
  EXPECT_FLOAT_EQ(c[0].box.height, 50);
  cv::Mat bad = (cv::Mat_<float>(1, 7) << 0, 0, 0, 1, 1, 99, 0.9);
  EXPECT_THROW(DecodeOutput(bad, OutputLayout::kYoloEndToEnd, {640, 640}, 0.25f, kC), InputError);
}

TEST(YoloDecode, LetterboxMapsBackToImage) {
  InputTransform t = InputTransform::Letterbox({640, 480}, {320, 320});
  EXPECT_DOUBLE_EQ(t.scale_x, 0.5);
  EXPECT_DOUBLE_EQ(t.pad_y, 40);
  cv::Rect2f r = t.ToImage(cv::Rect2f(10, 50, 100, 60));
  EXPECT_FLOAT_EQ(r.x, 20);
  EXPECT_FLOAT_EQ(r.y, 20);
  EXPECT_FLOAT_EQ(r.width, 200);
  EXPECT_FLOAT_EQ(r.height, 120);
  cv::Rect2f clipped = t.ToImage(cv::Rect2f(-10, 30, 50, 50));
  EXPECT_FLOAT_EQ(clipped.x, 0);
  EXPECT_FLOAT_EQ(clipped.y, 0);
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(0, 0, 255));
  cv::Mat in = ApplyInputTransform(img, t);
  EXPECT_EQ(in.size(), cv::Size(320, 320));
  EXPECT_EQ(in.at<cv::Vec3b>(10, 160), cv::Vec3b(114, 114, 114));
  EXPECT_EQ(in.at<cv::Vec3b>(160, 160), cv::Vec3b(0, 0, 255));
  InputTransform s = InputTransform::Stretch({640, 480}, {320, 320});
  cv::Rect2f rs = s.ToImage(cv::Rect2f(0, 0, 160, 160));
  EXPECT_FLOAT_EQ(rs.width, 320);
  EXPECT_FLOAT_EQ(rs.height, 240);
}

TEST(YoloDecode, NmsIsClassWise) {
  std::vector<Candidate> c = {{cv::Rect2f(0, 0, 100, 100), 0, 0.9f},
                              {cv::Rect2f(5, 5, 100, 100), 0, 0.8f},   // suppressed by the first
                              {cv::Rect2f(5, 5, 100, 100), 56, 0.7f},  // other class: kept
                              {cv::Rect2f(300, 300, 50, 50), 0, 0.6f}};
  auto keep = ClassWiseNms(c, 0.45f, 0);
  EXPECT_EQ(keep, (std::vector<int>{0, 2, 3}));
  EXPECT_EQ(ClassWiseNms(c, 0.45f, 2), (std::vector<int>{0, 2}));
}

TEST(YoloDecode, CfgRewriteSetsThreshInYoloSectionsOnly) {
  std::string cfg =
      "[net]\nwidth=416\nheight = 256\n[convolutional]\nthresh=0.7\n[yolo]\nmask=0,1\nignore_thresh = .5\n"
      "thresh = 0.25\ntruth_thresh = 1\n[yolo]\nclasses=80\n";
  cv::Size size;
  std::string out = RewriteDarknetCfg(cfg, 0.001f, &size);
  EXPECT_EQ(size, cv::Size(416, 256));
  EXPECT_NE(out.find("[convolutional]\nthresh=0.7"), std::string::npos);
  EXPECT_NE(out.find("ignore_thresh = .5"), std::string::npos);
  EXPECT_NE(out.find("truth_thresh = 1"), std::string::npos);
  EXPECT_EQ(out.find("thresh = 0.25"), std::string::npos);
  size_t first = out.find("[yolo]\nthresh = 0.001\n");
  ASSERT_NE(first, std::string::npos);
  EXPECT_NE(out.find("[yolo]\nthresh = 0.001\n", first + 1), std::string::npos);
}

}  // namespace
}  // namespace vitrine::detect
