#include "vitrine/cloud/backproject.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::cloud {
namespace {

PinholeCamera TestCamera() {
  PinholeCamera cam;
  cam.fx = 500;
  cam.fy = 520;
  cam.cx = 319.5;
  cam.cy = 239.5;
  cam.width = 640;
  cam.height = 480;
  return cam;
}

TEST(DisparityToDepth, ZEqualsFocalTimesBaselineOverDisparity) {
  cv::Mat d(2, 3, CV_32F);
  d.at<float>(0, 0) = 10;
  d.at<float>(0, 1) = 0;
  d.at<float>(0, 2) = -3;
  d.at<float>(1, 0) = std::numeric_limits<float>::infinity();
  d.at<float>(1, 1) = std::numeric_limits<float>::quiet_NaN();
  d.at<float>(1, 2) = 40;
  const cv::Mat z = DisparityToDepth(d, 800, -0.12);  // signed T_x
  EXPECT_FLOAT_EQ(z.at<float>(0, 0), 800 * 0.12 / 10);
  EXPECT_EQ(z.at<float>(0, 1), 0);
  EXPECT_EQ(z.at<float>(0, 2), 0);
  EXPECT_EQ(z.at<float>(1, 0), 0);
  EXPECT_EQ(z.at<float>(1, 1), 0);
  EXPECT_FLOAT_EQ(z.at<float>(1, 2), 800 * 0.12 / 40);
  EXPECT_THROW(DisparityToDepth(d, 0, 0.1), OptionsError);
  EXPECT_THROW(DisparityToDepth(d, 800, 0), OptionsError);
  EXPECT_THROW(DisparityToDepth(cv::Mat(), 800, 0.1), InputError);
}

TEST(DepthToCloud, TiltedPlaneGivesExactPoints) {
  const PinholeCamera cam = TestCamera();
  // Plane z = 2 + 0.001 u: every back-projected point must satisfy the pinhole equations.
  cv::Mat depth(cam.height, cam.width, CV_32F);
  cv::Mat color(cam.height, cam.width, CV_8UC3);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      depth.at<float>(v, u) = 2.0f + 0.001f * u;
      color.at<cv::Vec3b>(v, u) = cv::Vec3b(u % 256, v % 256, 7);  // BGR
    }
  }
  depth.at<float>(10, 10) = 0;  // invalid
  depth.at<float>(10, 11) = std::numeric_limits<float>::quiet_NaN();
  const PointCloud cloud = DepthToCloud(depth, color, cam);
  ASSERT_EQ(cloud.size(), static_cast<std::size_t>(cam.width * cam.height - 2));
  ASSERT_EQ(cloud.colors.size(), cloud.size());
  // Point for pixel (u=100, v=50): index = 50 * 640 + 100 (none removed before row 10).
  const std::size_t i = 50 * 640 + 100 - 2;
  const float z = 2.0f + 0.1f;
  EXPECT_NEAR(cloud.points[i].z(), z, 1e-6);
  EXPECT_NEAR(cloud.points[i].x(), (100 - 319.5) * z / 500, 1e-6);
  EXPECT_NEAR(cloud.points[i].y(), (50 - 239.5) * z / 520, 1e-6);
  EXPECT_EQ(cloud.colors[i], (Rgb{7, 50, 100}));
  for (std::size_t k = 0; k < cloud.size(); k += 997) {
    const Eigen::Vector3f& p = cloud.points[k];
    const double u = cam.fx * p.x() / p.z() + cam.cx;
    EXPECT_NEAR(p.z(), 2.0 + 0.001 * std::round(u), 2e-5);
  }
}

TEST(DepthToCloud, LimitsMaskStrideAndPose) {
  const PinholeCamera cam = TestCamera();
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(1.0f));
  depth(cv::Rect(0, 0, 320, 480)).setTo(5.0f);
  cv::Mat mask(cam.height, cam.width, CV_8U, cv::Scalar(255));
  mask(cv::Rect(0, 0, 640, 240)).setTo(0);
  BackprojectOptions opt;
  opt.max_depth = 2.0;
  EXPECT_EQ(DepthToCloud(depth, {}, cam, opt).size(), 320u * 480u);
  EXPECT_EQ(DepthToCloud(depth, {}, cam, opt, mask).size(), 320u * 240u);
  opt.stride = 2;
  EXPECT_EQ(DepthToCloud(depth, {}, cam, opt).size(), 160u * 240u);
  opt.stride = 1;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translation() = Eigen::Vector3d(1, 2, 3);
  pose.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const PointCloud moved = DepthToCloud(depth, {}, cam, opt, {}, pose);
  const PointCloud local = DepthToCloud(depth, {}, cam, opt);
  ASSERT_EQ(moved.size(), local.size());
  EXPECT_TRUE(moved.points[123].isApprox((pose * local.points[123].cast<double>()).cast<float>(), 1e-5f));
  EXPECT_FALSE(moved.HasColors());
  // Bad input.
  EXPECT_THROW(DepthToCloud(depth, cv::Mat(10, 10, CV_8UC3), cam), InputError);
  EXPECT_THROW(DepthToCloud(depth, {}, cam, {}, cv::Mat(10, 10, CV_8U)), InputError);
  EXPECT_THROW(DepthToCloud(cv::Mat(4, 4, CV_8U), {}, cam), InputError);
  opt.max_depth = -1;
  EXPECT_THROW(DepthToCloud(depth, {}, cam, opt), OptionsError);
}

// Colour comes from BGR, BGRA or grey images, every column of a sampled row included (the
// last one is read byte by byte: a whole-word read could pass the image's end).
TEST(DepthToCloud, ColourFromBgrBgraAndGreyInEveryColumn) {
  PinholeCamera cam = TestCamera();
  cam.width = 7;
  cam.height = 3;
  cam.cx = 3;
  cam.cy = 1;
  const cv::Mat depth(3, 7, CV_32F, cv::Scalar(1.5f));
  cv::Mat bgr(3, 7, CV_8UC3), bgra, grey;
  for (int v = 0; v < 3; ++v) {
    for (int u = 0; u < 7; ++u) bgr.at<cv::Vec3b>(v, u) = cv::Vec3b(10 * u + v, 100 + u, 200 + v);
  }
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  for (int stride : {1, 2}) {
    BackprojectOptions opt;
    opt.stride = stride;
    for (const cv::Mat* image : {&bgr, &bgra, &grey}) {
      // Also a view into a larger image (rows not contiguous), ending at that image's end.
      cv::Mat big(5, 9, image->type(), cv::Scalar::all(77));
      image->copyTo(big(cv::Rect(2, 2, 7, 3)));
      for (const cv::Mat& colour : {*image, big(cv::Rect(2, 2, 7, 3))}) {
        const PointCloud cloud = DepthToCloud(depth, colour, cam, opt);
        ASSERT_EQ(cloud.size(), static_cast<std::size_t>(((3 + stride - 1) / stride) * ((7 + stride - 1) / stride)));
        std::size_t i = 0;
        for (int v = 0; v < 3; v += stride) {
          for (int u = 0; u < 7; u += stride, ++i) {
            const std::uint8_t* px = colour.ptr<std::uint8_t>(v) + u * colour.channels();
            const Rgb want = colour.channels() == 1 ? Rgb{px[0], px[0], px[0]} : Rgb{px[2], px[1], px[0]};
            EXPECT_EQ(cloud.colors[i], want) << "pixel " << u << "," << v << " channels " << colour.channels();
          }
        }
      }
    }
  }
}

TEST(DisparityToCloud, MatchesReprojectImageTo3DAndDepthPath) {
  const auto calib = StereoCalibration::Ideal({64, 48}, 100.0, 31.5, 23.5, 0.1);
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(calib.K1, calib.D1, calib.K2, calib.D2, calib.image_size, calib.R, calib.T, R1, R2, P1, P2, Q,
                    cv::CALIB_ZERO_DISPARITY, 0);
  cv::Mat disparity(48, 64, CV_32F);
  cv::randu(disparity, 5.0, 30.0);
  disparity.at<float>(3, 3) = 0;
  disparity.at<float>(4, 4) = -1;
  BackprojectOptions opt;
  opt.min_depth = 0;
  opt.max_depth = 100;
  const PointCloud cloud = DisparityToCloud(disparity, {}, Q, opt);
  ASSERT_EQ(cloud.size(), 64u * 48u - 2);
  cv::Mat xyz;
  cv::reprojectImageTo3D(disparity, xyz, Q, false, CV_32F);
  const cv::Vec3f ref = xyz.at<cv::Vec3f>(20, 30);
  const Eigen::Vector3f& p = cloud.points[20 * 64 + 30 - 2];
  EXPECT_NEAR(p.x(), ref[0], 1e-5);
  EXPECT_NEAR(p.y(), ref[1], 1e-5);
  EXPECT_NEAR(p.z(), ref[2], 1e-5);
  // Same point through disparity -> depth -> pinhole.
  PinholeCamera cam;
  cam.fx = cam.fy = P1.at<double>(0, 0);
  cam.cx = P1.at<double>(0, 2);
  cam.cy = P1.at<double>(1, 2);
  cam.width = 64;
  cam.height = 48;
  const PointCloud via_depth = DepthToCloud(DisparityToDepth(disparity, cam.fx, 0.1), {}, cam, opt);
  ASSERT_EQ(via_depth.size(), cloud.size());
  EXPECT_TRUE(via_depth.points[20 * 64 + 30 - 2].isApprox(p, 1e-5f));
  EXPECT_THROW(DisparityToCloud(disparity, {}, cv::Mat::eye(3, 3, CV_64F)), InputError);
}

}  // namespace
}  // namespace vitrine::cloud
