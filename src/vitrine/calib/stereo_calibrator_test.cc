// Calibration on the two real chessboard sets in ../shared/data/calib (see its README).
#include "vitrine/calib/stereo_calibrator.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "vitrine/calib/rectifier.h"
#include <opencv2/imgproc.hpp>
#include <fmt/format.h>
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::calib {
namespace {

std::vector<StereoImagePair> OpenCvSamplePairs() {
  const auto dir = testing::SharedData("calib/opencv_stereo_chessboard");
  std::vector<fs::path> left, right;
  for (int i : {1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14}) {
    left.push_back(dir / fmt::format("left{:02d}.jpg", i));
    right.push_back(dir / fmt::format("right{:02d}.jpg", i));
  }
  return PairsFromLists(left, right);
}

// ELP upstream naming is swapped: right_cam_N is the physically left view.
std::vector<StereoImagePair> ElpPairs(bool upstream_names) {
  const auto dir = testing::SharedData("calib/elp_usb_stereo_9x6");
  std::vector<fs::path> a, b;
  for (int i = 0; i < 50; ++i) {
    a.push_back(dir / fmt::format("right_cam_{}.jpg", i));
    b.push_back(dir / fmt::format("left_cam_{}.jpg", i));
  }
  return upstream_names ? PairsFromLists(b, a) : PairsFromLists(a, b);
}

StereoCalibrationOptions Options(double square) {
  StereoCalibrationOptions o;
  o.board = ParseBoardSpec("9x6", square);
  return o;
}

TEST(StereoCalibration, OpenCvSampleMatchesReference) {
  const auto report = CalibrateStereo(OpenCvSamplePairs(), Options(1.0));
  EXPECT_EQ(report.used_views, 13);
  EXPECT_NEAR(report.mono_rms_left_px, 0.408, 0.02);
  EXPECT_NEAR(report.mono_rms_right_px, 0.458, 0.02);
  EXPECT_NEAR(report.stereo_rms_px, 0.447, 0.02);
  const auto& c = report.calibration;
  EXPECT_NEAR(c.K1.at<double>(0, 0), 536.06, 2.0);
  EXPECT_NEAR(c.K2.at<double>(0, 0), 542.34, 2.0);
  EXPECT_NEAR(c.T.at<double>(0), -3.344, 0.03);
  EXPECT_GT(report.baseline, 0);
  EXPECT_LT(report.epipolar_mean_px, 0.5);
  for (const auto& w : report.warnings) EXPECT_EQ(w.find("negative baseline"), std::string::npos) << w;
  for (const auto& f : report.frames) {
    EXPECT_TRUE(f.used);
    EXPECT_GT(f.rms_left_px, 0);
    EXPECT_LT(f.rms_left_px, 1.5);
  }
}

TEST(StereoCalibration, ElpUsbCameraMetricBaselineAndSwapWarning) {
  const auto report = CalibrateStereo(ElpPairs(false), Options(0.025));
  EXPECT_EQ(report.used_views, 34);
  EXPECT_NEAR(report.mono_rms_left_px, 0.372, 0.03);
  EXPECT_NEAR(report.stereo_rms_px, 1.918, 0.1);
  EXPECT_NEAR(report.calibration.T.at<double>(0), -0.0590, 0.002);
  EXPECT_NEAR(report.baseline, 0.059, 0.002);
  EXPECT_NEAR(report.calibration.K1.at<double>(0, 0), 422.15, 3.0);
  bool rms_warning = false;
  for (const auto& w : report.warnings) rms_warning |= w.find("stereo RMS") != std::string::npos;
  EXPECT_TRUE(rms_warning) << "1.9 px stereo RMS should be flagged";
  int skipped = 0;
  for (const auto& f : report.frames) {
    if (!f.used) {
      ++skipped;
      EXPECT_NE(f.skip_reason.find("board not found"), std::string::npos);
    }
  }
  EXPECT_EQ(skipped, 16);

  // The upstream file names put the views the wrong way round: the tool must notice.
  const auto swapped = CalibrateStereo(ElpPairs(true), Options(0.025));
  EXPECT_LT(swapped.baseline, 0);
  bool swap_warning = false;
  for (const auto& w : swapped.warnings) swap_warning |= w.find("swapped") != std::string::npos;
  EXPECT_TRUE(swap_warning);
}

// Ten of the ELP's 34 pairs were exposed at different instants (per-view stereo RMS ~3 px
// against ~1.3 px): dropping them brings the stereo RMS down to the mono level.
TEST(StereoCalibration, ElpDroppingUnsynchronisedPairsRestoresTheStereoRms) {
  StereoCalibrationOptions o = Options(0.025);
  o.max_view_rms_px = 2.0;
  const auto report = CalibrateStereo(ElpPairs(false), o);
  EXPECT_EQ(report.used_views, 24);
  EXPECT_LT(report.stereo_rms_px, 0.5);
  EXPECT_LT(report.epipolar_mean_px, 0.2);
  EXPECT_NEAR(report.baseline, 0.0578, 0.001);
  int dropped = 0;
  for (const auto& f : report.frames) dropped += f.skip_reason.find("stereo reprojection RMS") != std::string::npos;
  EXPECT_EQ(dropped, 10);
  // Never below min_views, whatever the threshold.
  o.max_view_rms_px = 0.01;
  o.min_views = 8;
  EXPECT_EQ(CalibrateStereo(ElpPairs(false), o).used_views, 8);
  o.max_view_rms_px = -1;
  EXPECT_THROW(CalibrateStereo(ElpPairs(false), o), OptionsError);
}

TEST(StereoCalibration, RectificationAlignsRowsOfRedetectedCorners) {
  const auto report = CalibrateStereo(OpenCvSamplePairs(), Options(1.0));
  Rectifier rectifier(report.calibration);
  const auto dir = testing::SharedData("calib/opencv_stereo_chessboard");
  const auto rect = rectifier.Rectify(ReadImage(dir / "left01.jpg", 0), ReadImage(dir / "right01.jpg", 0));
  const auto l = DetectChessboard(rect.left, ParseBoardSpec("9x6", 1));
  const auto r = DetectChessboard(rect.right, ParseBoardSpec("9x6", 1));
  ASSERT_TRUE(l && r);
  double max_dy = 0;
  for (std::size_t k = 0; k < l->size(); ++k) {
    max_dy = std::max(max_dy, static_cast<double>(std::abs((*l)[k].y - (*r)[k].y)));
    EXPECT_GT((*l)[k].x, (*r)[k].x) << "positive disparity expected";
  }
  EXPECT_LT(max_dy, 1.0);
  const cv::Mat preview = MakeEpipolarPreview(rect);
  EXPECT_EQ(preview.cols, 2 * rect.left.cols);
}

TEST(StereoCalibration, TooFewViewsIsAClearError) {
  auto pairs = OpenCvSamplePairs();
  pairs.resize(3);
  try {
    CalibrateStereo(pairs, Options(1.0));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at least 5"), std::string::npos) << e.what();
  }
}

TEST(StereoCalibration, BadImagesNameTheFile) {
  testing::TempDir dir;
  const auto src = testing::SharedData("calib/opencv_stereo_chessboard");
  cv::Mat small;
  cv::resize(ReadImage(src / "right01.jpg"), small, {320, 240});
  WriteImage(dir / "small.png", small);
  WriteFileAtomically(dir / "corrupt.jpg", "not a jpeg");
  try {
    CalibrateStereo(PairsFromLists({src / "left01.jpg"}, {dir / "small.png"}), Options(1.0));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("small.png"), std::string::npos) << e.what();
  }
  EXPECT_THROW(CalibrateStereo(PairsFromLists({dir / "corrupt.jpg"}, {src / "right01.jpg"}), Options(1.0)), InputError);
  EXPECT_THROW(PairsFromLists({src / "left01.jpg"}, {}), InputError);
}

TEST(Rectifier, RejectsWrongImageSize) {
  const auto calib = StereoCalibration::Ideal({64, 48}, 50, 32, 24, 0.1);
  Rectifier rectifier(calib);
  cv::Mat img(48, 64, CV_8UC1, cv::Scalar(7));
  EXPECT_NO_THROW(rectifier.Rectify(img, img));
  cv::Mat other(40, 64, CV_8UC1);
  EXPECT_THROW(rectifier.Rectify(img, other, "pair 3"), InputError);
}

}  // namespace
}  // namespace vitrine::calib
