#include "vitrine/cloud/measure.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

TEST(Measure, CsvPairsSnapToTheCloudAndSummarise) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "p.csv",
                      "label,x1,y1,z1,x2,y2,z2,true\n"
                      "a,0,0,0,1,0,0,1.0\n"
                      "# comment\n"
                      "b, 0,0,0 ,0,2,0, 2.1\n");
  const LengthPairs pairs = ReadLengthPairsCsv(dir / "p.csv");
  ASSERT_FALSE(pairs.pixels);
  ASSERT_EQ(pairs.pairs.size(), 2u);
  auto rows = MeasureLengths(pairs.pairs);
  EXPECT_DOUBLE_EQ(rows[0].measured, 1.0);
  EXPECT_NEAR(rows[1].deviation, -0.1, 1e-12);
  const LengthSummary s = Summarise(rows);
  EXPECT_NEAR(s.mean, -0.05, 1e-12);
  EXPECT_NEAR(s.mean_abs, 0.05, 1e-12);
  EXPECT_NEAR(s.max_abs, 0.1, 1e-12);
  EXPECT_NEAR(s.std, std::sqrt(2 * 0.05 * 0.05), 1e-12);
  EXPECT_NE(FormatLengthReport(rows, s).find("# mean_abs 0.050000"), std::string::npos);
  // Snapping: ends become centroids of nearby cloud points.
  PointCloud cloud;
  cloud.points = {{0.001f, 0, 0}, {-0.001f, 0, 0}, {1.004f, 0, 0}, {0, 2, 0}};
  rows = MeasureLengths(pairs.pairs, &cloud, 0.01);
  EXPECT_NEAR(rows[0].measured, 1.004, 1e-6);
  std::vector<LengthPair> far = {{"far", {5, 5, 5}, {0, 0, 0}, 1}};
  EXPECT_THROW(MeasureLengths(far, &cloud, 0.01), InputError);
  WriteFileAtomically(dir / "bad.csv", "label,x1\nq,1\n");
  EXPECT_THROW(ReadLengthPairsCsv(dir / "bad.csv"), InputError);
  WriteFileAtomically(dir / "bad2.csv", "label,u1,v1,u2,v2,true\nq,1,2,3,x,5\n");
  EXPECT_THROW(ReadLengthPairsCsv(dir / "bad2.csv"), InputError);
}

TEST(Measure, PixelPairsThroughDisparityAndChessboardSpansAreExact) {
  // Fronto-parallel board at Z = 1 m seen by an ideal rectified rig: disparity = f b / Z.
  const auto calib = StereoCalibration::Ideal({640, 480}, 500.0, 319.5, 239.5, 0.1);
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(calib.K1, calib.D1, calib.K2, calib.D2, calib.image_size, calib.R, calib.T, R1, R2, P1, P2, Q,
                    cv::CALIB_ZERO_DISPARITY, 0);
  cv::Mat disparity(480, 640, CV_32F, cv::Scalar(500.0f * 0.1f / 1.0f));
  std::vector<Eigen::Vector3d> corners;
  std::vector<cv::Point2f> left, right;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 9; ++c) {
      const Eigen::Vector3d p(-0.1 + 0.025 * c, -0.06 + 0.025 * r, 1.0);
      const cv::Point2f uv(static_cast<float>(500 * p.x() / p.z() + 319.5), static_cast<float>(500 * p.y() / p.z() + 239.5));
      left.push_back(uv);
      right.push_back(uv - cv::Point2f(50, 0));
      corners.push_back(PointAtPixel(disparity, Q, {uv.x, uv.y}));
    }
  }
  const auto spans = ChessboardSpans(corners, 9, 6, 0.025);
  EXPECT_EQ(spans.size(), static_cast<std::size_t>(6 * (8 + 7 + 6 + 5 + 4 + 3 + 2 + 1) + 9 * (5 + 4 + 3 + 2 + 1)));
  const LengthSummary s = Summarise(MeasureLengths(spans));
  EXPECT_LT(s.max_abs, 1e-5);
  const LengthSummary t = Summarise(MeasureLengths(ChessboardSpans(TriangulateRectified(left, right, Q), 9, 6, 0.025)));
  EXPECT_LT(t.max_abs, 1e-5);
  cv::Mat empty(480, 640, CV_32F, cv::Scalar(0));
  EXPECT_THROW(PointAtPixel(empty, Q, {10, 10}), InputError);
}

TEST(Measure, ChessboardSpanPairsFromRawDistortedViewsAreExact) {
  // A real-looking rig: distortion, a slightly rotated right camera; rectified by OpenCV.
  StereoCalibration calib = StereoCalibration::Ideal({640, 480}, 500.0, 319.5, 239.5, 0.1);
  calib.D1 = (cv::Mat_<double>(1, 5) << -0.05, 0.01, 0.0005, -0.0003, 0);
  calib.D2 = (cv::Mat_<double>(1, 5) << -0.04, 0.008, -0.0002, 0.0004, 0);
  const cv::Mat rvec = (cv::Mat_<double>(3, 1) << 0.01, -0.02, 0.005);
  cv::Rodrigues(rvec, calib.R);
  calib.T = (cv::Mat_<double>(3, 1) << -0.1, 0.002, 0.001);
  cv::stereoRectify(calib.K1, calib.D1, calib.K2, calib.D2, calib.image_size, calib.R, calib.T, calib.R1, calib.R2,
                    calib.P1, calib.P2, calib.Q, cv::CALIB_ZERO_DISPARITY, 0);
  // A tilted 9x6 board about 1 m away, in the left camera's frame.
  std::vector<cv::Point3d> board;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 9; ++c) board.emplace_back(-0.1 + 0.025 * c, -0.06 + 0.025 * r * std::cos(0.3), 1.0 + 0.025 * r * std::sin(0.3));
  }
  std::vector<cv::Point2d> l64, r64;
  cv::projectPoints(board, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), calib.K1, calib.D1, l64);
  cv::projectPoints(board, rvec, calib.T, calib.K2, calib.D2, r64);
  std::vector<cv::Point2f> left(l64.begin(), l64.end()), right(r64.begin(), r64.end());

  ChessboardMeasureOptions o;
  o.cols = 9;
  o.rows = 6;
  o.square = 0.025;
  o.rectify = true;
  const auto spans = ChessboardSpanPairs(left, &right, nullptr, calib, o);
  EXPECT_EQ(spans.size(), static_cast<std::size_t>(6 * (8 + 7 + 6 + 5 + 4 + 3 + 2 + 1) + 9 * (5 + 4 + 3 + 2 + 1)));
  EXPECT_DOUBLE_EQ(spans.back().true_length, 8 * 0.025);  // the last span: 8 squares along row 5
  const LengthSummary s = Summarise(MeasureLengths(spans));
  EXPECT_LT(s.max_abs, 2e-5);  // what remains is undistortPoints' iterative inversion
  // A right view numbered from the other end gives the same spans.
  std::vector<cv::Point2f> reversed(right.rbegin(), right.rend());
  EXPECT_LT(Summarise(MeasureLengths(ChessboardSpanPairs(left, &reversed, nullptr, calib, o))).max_abs, 2e-5);
  // Skipping the rectification of raw corners is visibly wrong: the mapping matters.
  o.rectify = false;
  EXPECT_GT(Summarise(MeasureLengths(ChessboardSpanPairs(left, &right, nullptr, calib, o))).max_abs, 1e-3);

  // Disparity mode: an ideal rectified rig and a fronto-parallel board at 1 m.
  const auto ideal0 = StereoCalibration::Ideal({640, 480}, 500.0, 319.5, 239.5, 0.1);
  StereoCalibration ideal = ideal0;
  cv::stereoRectify(ideal.K1, ideal.D1, ideal.K2, ideal.D2, ideal.image_size, ideal.R, ideal.T, ideal.R1, ideal.R2,
                    ideal.P1, ideal.P2, ideal.Q, cv::CALIB_ZERO_DISPARITY, 0);
  const cv::Mat disparity(480, 640, CV_32F, cv::Scalar(50.0f));
  std::vector<cv::Point2f> flat;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 9; ++c) flat.emplace_back(static_cast<float>(500 * (-0.1 + 0.025 * c) + 319.5), static_cast<float>(500 * (-0.06 + 0.025 * r) + 239.5));
  }
  EXPECT_LT(Summarise(MeasureLengths(ChessboardSpanPairs(flat, nullptr, &disparity, ideal, o))).max_abs, 1e-5);

  EXPECT_THROW(ChessboardSpanPairs(flat, nullptr, nullptr, ideal, o), OptionsError);
  std::vector<cv::Point2f> short_list(flat.begin(), flat.end() - 1);
  EXPECT_THROW(ChessboardSpanPairs(short_list, nullptr, &disparity, ideal, o), InputError);
  StereoCalibration unrectified = ideal0;
  unrectified.R1 = cv::Mat();
  unrectified.Q = cv::Mat();
  EXPECT_THROW(ChessboardSpanPairs(flat, nullptr, &disparity, unrectified, o), InputError);
  o.square = 0;
  EXPECT_THROW(ChessboardSpanPairs(flat, nullptr, &disparity, ideal, o), OptionsError);
}

}  // namespace
}  // namespace vitrine::cloud
