#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/pose/plane_camera_io.h"
#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/pose/yaw_evaluation.h"
#include "vitrine/pose/yaw_synthetic.h"

namespace vitrine::pose {
namespace {

// Found reviewing the fuzzed parsers: "width": 1e300 went through nlohmann's unchecked
// float-to-int cast (undefined behaviour) and came out as a garbage size.
TEST(PlaneCameraIo, ImageSizeMustBeANonNegativeInteger) {
  const std::string rest = R"("fx": 500, "fy": 500, "cx": 320, "cy": 240, "plane_from_camera": [1,0,0,0, 0,1,0,0, 0,0,1,2, 0,0,0,1])";
  for (const char* width : {"1e300", "-4", "2.5", "\"640\""}) {
    try {
      ParsePlaneCamera("{" + rest + R"(, "width": )" + width + "}", "cam.json");
      ADD_FAILURE() << "width " << width << " accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "cam.json");
      EXPECT_NE(std::string(e.what()).find("width must be a non-negative integer"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(ParsePlaneCamera("{" + rest + R"(, "width": 640})", "cam.json").camera.width, 640);
}

TEST(YawSynthetic, ScenesAreReproducibleAndVaried) {
  YawSceneOptions o;
  const YawScene a = RenderYawScene(o, 3), b = RenderYawScene(o, 3), c = RenderYawScene(o, 4);
  ASSERT_EQ(a.image.size(), cv::Size(640, 480));
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0);
  EXPECT_EQ(a.yaw_deg, b.yaw_deg);
  EXPECT_NE(a.yaw_deg, c.yaw_deg);
  EXPECT_GT(cv::norm(a.image, c.image, cv::NORM_L1), 0);
  // The object is inside the image and the jittered box overlaps it.
  EXPECT_GT((a.true_box & cv::Rect2d(0, 0, 640, 480)).area(), 0.8 * a.true_box.area());
  EXPECT_GT((a.box & a.true_box).area(), 0.6 * a.true_box.area());
  EXPECT_THROW(RenderYawScene(YawSceneOptions{.classes = {"sofa"}}, 0), OptionsError);
}

TEST(YawEstimator, SyntheticScenesWithinTwoDegreesMean) {
  YawSceneOptions o;
  o.seed = 11;
  const YawEvaluation ev = EvaluateYawSynthetic(36, o, {}, 1);
  const YawEvalSummary& all = ev.summary.back();
  ASSERT_EQ(all.group, "all");
  EXPECT_EQ(all.count, 36);
  EXPECT_LE(all.failures, 1);
  EXPECT_LT(all.mean, 1.0);  // target <= 2 deg (seed B: 8.03)
  EXPECT_LT(all.max, 5.0);
  EXPECT_GT(all.r2, 0.99);
}

TEST(YawEstimator, OtsuSegmentationAlsoWorksOnDarkKeyboards) {
  YawSceneOptions o;
  o.classes = {"keyboard"};
  o.seed = 5;
  YawOptions y;
  y.segmentation = YawOptions::Segmentation::kOtsu;
  const YawEvaluation ev = EvaluateYawSynthetic(12, o, y, 1);
  EXPECT_LT(ev.summary.back().median, 3.0);
}

TEST(YawEstimator, ImageAngleWithoutGeometry) {
  // A dark rotated rectangle on a light background, seen without camera geometry.
  cv::Mat img(300, 400, CV_8UC3, cv::Scalar(200, 200, 200));
  const cv::RotatedRect rr(cv::Point2f(200, 150), cv::Size2f(220, 70), -30.f);  // OpenCV: clockwise in image = +30 deg y-up
  cv::Point2f p[4];
  rr.points(p);
  std::vector<cv::Point> poly(p, p + 4);
  cv::fillConvexPoly(img, poly, cv::Scalar(40, 40, 40), cv::LINE_AA);
  const cv::Rect2d box = rr.boundingRect2f();
  const YawResult r = EstimateYaw(img, box);
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_FALSE(r.rectified);
  EXPECT_NEAR(r.yaw_deg, 30.0, 0.7);
  EXPECT_GT(r.confidence, 0.8);
  EXPECT_GT(r.aspect, 2.5);
}

TEST(YawEstimator, BadInputs) {
  cv::Mat img(100, 100, CV_8UC3, cv::Scalar(128, 128, 128));
  EXPECT_THROW(EstimateYaw(cv::Mat(), cv::Rect2d(0, 0, 10, 10)), InputError);
  const YawResult outside = EstimateYaw(img, cv::Rect2d(500, 500, 20, 20));
  EXPECT_FALSE(outside.ok);
  EXPECT_FALSE(outside.failure.empty());
  const YawResult blank = EstimateYaw(img, cv::Rect2d(20, 20, 60, 60), YawOptions{.segmentation = YawOptions::Segmentation::kOtsu});
  EXPECT_EQ(blank.confidence, 0.0);
  YawOptions bad;
  bad.rectified_size = 4;
  EXPECT_THROW(EstimateYaw(img, cv::Rect2d(20, 20, 60, 60), bad), OptionsError);
}

TEST(YawEstimator, AngleDifferenceWraps) {
  EXPECT_DOUBLE_EQ(AngleDifferenceDeg(179, -179), 2);
  EXPECT_DOUBLE_EQ(AngleDifferenceDeg(10, 350), 20);
  EXPECT_DOUBLE_EQ(AngleDifferenceDeg(-45, 45), 90);
}

}  // namespace
}  // namespace vitrine::pose

namespace vitrine::pose {
namespace {

// GrabCut draws from OpenCV's thread RNG; the estimate must not depend on what used it before.
TEST(YawEstimator, IndependentOfTheRngStateLeftByEarlierCalls) {
  const YawScene scene = RenderYawScene(YawSceneOptions{}, 3);
  const YawResult first = EstimateYaw(scene.image, scene.box, {}, &scene.geometry);
  cv::theRNG().state = 987654321ULL;
  cv::Mat noise(50, 50, CV_32F);
  cv::randu(noise, 0, 1);
  const YawResult second = EstimateYaw(scene.image, scene.box, {}, &scene.geometry);
  ASSERT_TRUE(first.ok && second.ok);
  EXPECT_EQ(first.yaw_deg, second.yaw_deg);
  EXPECT_EQ(cv::countNonZero(first.mask != second.mask), 0);
}

}  // namespace
}  // namespace vitrine::pose
