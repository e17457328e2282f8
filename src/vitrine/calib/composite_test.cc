#include "vitrine/calib/composite.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "vitrine/calib/chessboard.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::calib {
namespace {

TEST(Composite, ElpSideBySideFrameSplitsIntoTheTwoViews) {
  const auto dir = testing::SharedData("calib/elp_usb_stereo_9x6");
  const cv::Mat sbs = ReadImage(dir / "sbs_reconstructed/sbs_11.png", cv::IMREAD_COLOR);
  ASSERT_EQ(sbs.size(), cv::Size(1280, 480));
  const StereoFrame f = SplitComposite(sbs, {});
  const cv::Mat left = ReadImage(dir / "right_cam_11.jpg", cv::IMREAD_COLOR);  // upstream names are swapped
  const cv::Mat right = ReadImage(dir / "left_cam_11.jpg", cv::IMREAD_COLOR);
  EXPECT_EQ(cv::norm(f.left, left, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(f.right, right, cv::NORM_INF), 0);
}

TEST(Composite, TopBottomSwappedAndExplicitColumn) {
  cv::Mat frame(10, 6, CV_8UC1);
  for (int r = 0; r < 10; ++r) frame.row(r).setTo(r);
  CompositeOptions tb;
  tb.layout = CompositeLayout::kTopBottom;
  tb.first_is_left = false;
  const auto f = SplitComposite(frame, tb);
  EXPECT_EQ(f.left.at<uchar>(0, 0), 5);
  EXPECT_EQ(f.right.at<uchar>(4, 0), 4);
  CompositeOptions col;
  col.split_at = 2;
  const auto g = SplitComposite(frame, col);
  EXPECT_EQ(g.left.cols, 2);
  EXPECT_EQ(g.right.cols, 4);
}

TEST(Composite, ImpossibleSplitsAreErrors) {
  cv::Mat odd(4, 7, CV_8UC1);
  EXPECT_THROW(SplitComposite(odd, {}, "odd.png"), InputError);
  CompositeOptions o;
  o.split_at = 7;
  EXPECT_THROW(SplitComposite(odd, o), InputError);
  EXPECT_THROW(SplitComposite(cv::Mat(), {}), InputError);
  EXPECT_THROW(ParseCompositeLayout("diagonal"), OptionsError);
}

TEST(Board, ParseAndCheck) {
  const auto b = ParseBoardSpec("9x6", 0.025);
  EXPECT_EQ(b.inner_corners, cv::Size(9, 6));
  const auto pts = b.ObjectPoints();
  ASSERT_EQ(pts.size(), 54u);
  EXPECT_FLOAT_EQ(pts[1].x, 0.025f);
  EXPECT_FLOAT_EQ(pts[9].y, 0.025f);
  EXPECT_THROW(ParseBoardSpec("9by6", 1), OptionsError);
  EXPECT_THROW(ParseBoardSpec("9x6", -1), OptionsError);
  EXPECT_THROW(ParseBoardSpec("6x6", 1), OptionsError);
}

TEST(Board, NotFoundInBlankImage) {
  cv::Mat blank(240, 320, CV_8UC1, cv::Scalar(128));
  EXPECT_FALSE(DetectChessboard(blank, ParseBoardSpec("9x6", 1)).has_value());
}

}  // namespace
}  // namespace vitrine::calib
