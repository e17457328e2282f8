#include "vitrine/eval/stereo_metrics_run.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/eval/stereo_metrics_render.h"
#include "vitrine/stereo/opencv_matchers.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::eval {
namespace {

using vitrine::testing::SharedData;
using vitrine::testing::TempDir;
constexpr float kInf = std::numeric_limits<float>::infinity();

// A small PFM scene (plane of disparity 4 + x/20) in the synthetic layout.
fs::path WriteScene(const fs::path& dir) {
  fs::create_directories(dir);
  cv::Mat img(20, 40, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::imwrite((dir / "left.png").string(), img);
  cv::imwrite((dir / "right.png").string(), img);
  cv::Mat gt(20, 40, CV_32FC1);
  for (int r = 0; r < gt.rows; ++r) {
    for (int c = 0; c < gt.cols; ++c) gt.at<float>(r, c) = 4.0f + c / 20.0f;
  }
  gt.at<float>(0, 0) = kInf;
  WritePfm(dir / "gt.pfm", gt);
  std::ofstream(dir / "meta.json") << R"({"gt": "gt.pfm", "gt_scale": 1, "gt_invalid": "inf", "max_disp": 16})";
  return dir;
}

TEST(StereoEvalRun, RegistryKeepsOrderAndRejectsDuplicates) {
  StereoMethodRegistry reg;
  auto fn = [](const cv::Mat& l, const cv::Mat&, int) { return cv::Mat(l.size(), CV_32FC1, cv::Scalar(0)); };
  reg.Add("b", "second letter", fn);
  reg.Add("a", "first letter", fn);
  EXPECT_EQ(reg.Names(), (std::vector<std::string>{"b", "a"}));
  EXPECT_NE(reg.Find("a"), nullptr);
  EXPECT_EQ(reg.Find("c"), nullptr);
  EXPECT_THROW(reg.Add("a", "again", fn), Error);
  EXPECT_THROW(reg.Add("", "nameless", fn), Error);
  EXPECT_NE(reg.Describe().find("b: second letter"), std::string::npos);
}

TEST(StereoEvalRun, PrecomputedSpecAndPattern) {
  const StereoEvalMethod m = ParsePrecomputedMethod("mine=out/{scene}/d_{scene}.pfm");
  EXPECT_EQ(m.name, "mine");
  EXPECT_EQ(ExpandDisparityPattern(m.disparity_pattern, "cones"), fs::path("out/cones/d_cones.pfm"));
  EXPECT_EQ(ExpandDisparityPattern("fixed.pfm", "x"), fs::path("fixed.pfm"));
  EXPECT_THROW(ParsePrecomputedMethod("noequals"), OptionsError);
  EXPECT_THROW(ParsePrecomputedMethod("=path"), OptionsError);
  EXPECT_THROW(ParsePrecomputedMethod("name="), OptionsError);
}

TEST(StereoEvalRun, RunsMatchersAndPrecomputedFilesWithOutputs) {
  TempDir tmp;
  const fs::path scene = WriteScene(tmp / "plane");
  // One method that is off by one pixel on the right half, evaluated live ...
  StereoEvalMethod live;
  live.name = "half_off";
  live.matcher = [&](const cv::Mat& l, const cv::Mat&, int max_disp) {
    EXPECT_EQ(max_disp, 16);
    cv::Mat d = ReadPfm(scene / "gt.pfm");
    d.colRange(20, 40) += 1.5f;
    d.colRange(0, 2).setTo(kInf);  // no estimate on the left border
    return d;
  };
  StereoEvalOptions options;
  options.error_map_dir = tmp / "maps";
  options.save_disparity_dir = tmp / "disp";
  options.error_map_threshold_px = 1.0;
  options.progress = false;
  StereoEvalResult r = RunStereoEvaluation({scene}, {live}, options);
  ASSERT_EQ(r.rows.size(), 1u);
  const StereoMetrics& m = r.rows[0].metrics;
  EXPECT_EQ(m.mask_pixels, 799);
  EXPECT_NEAR(m.Bad(1.0), 100.0 * (20 * 20 + 39) / 799, 1e-9);
  EXPECT_NEAR(m.Bad(2.0), 100.0 * 39 / 799, 1e-9);
  EXPECT_NEAR(m.avg_err_px, 1.5 * 400 / 760, 1e-6);
  EXPECT_NEAR(m.density_pct, 100.0 * 760 / 800, 1e-9);
  EXPECT_FALSE(std::isnan(r.rows[0].time_ms));
  EXPECT_TRUE(fs::exists(tmp / "maps" / "plane_gt.png"));
  EXPECT_TRUE(fs::exists(tmp / "maps" / "plane_half_off_disp.png"));
  const cv::Mat error_map = cv::imread((tmp / "maps" / "plane_half_off_error.png").string());
  ASSERT_FALSE(error_map.empty());
  EXPECT_GT(error_map.rows, 20);  // image plus legend
  EXPECT_EQ(error_map.cols, 40);
  // Bad pixels are red, missing ones white.
  EXPECT_EQ(error_map.at<cv::Vec3b>(10, 30), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(error_map.at<cv::Vec3b>(10, 1), cv::Vec3b(255, 255, 255));

  // ... and the same disparities read back as a precomputed method give the same numbers.
  const StereoEvalMethod files = ParsePrecomputedMethod("files=" + (tmp / "disp" / "{scene}_half_off.pfm").string());
  const auto again = RunStereoEvaluation({scene}, {files}, options);  // (m refers into r: keep r alive)
  EXPECT_DOUBLE_EQ(again.rows[0].metrics.Bad(1.0), m.Bad(1.0));
  EXPECT_DOUBLE_EQ(again.rows[0].metrics.avg_err_px, m.avg_err_px);
  EXPECT_TRUE(std::isnan(again.rows[0].time_ms));
  ASSERT_EQ(again.means.size(), 1u);
  EXPECT_EQ(again.means[0].scene, "mean");

  const std::string csv = FormatStereoEvalCsv(again);
  EXPECT_EQ(csv.rfind("scene,method,mask,", 0), 0u);
  EXPECT_NE(csv.find("\nplane,files,all,40,20,16,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nmean,files,"), std::string::npos);
  const std::string table = FormatStereoEvalTable(again);
  EXPECT_NE(table.find("plane"), std::string::npos);
  EXPECT_NE(table.find("bad-2"), std::string::npos);
}

TEST(StereoEvalRun, ReportsBrokenMethodsAndFiles) {
  TempDir tmp;
  const fs::path scene = WriteScene(tmp / "plane");
  StereoEvalOptions options;
  options.progress = false;
  StereoEvalMethod wrong;
  wrong.name = "wrong_size";
  wrong.matcher = [](const cv::Mat&, const cv::Mat&, int) { return cv::Mat(3, 3, CV_32FC1, cv::Scalar(1)); };
  EXPECT_THROW(RunStereoEvaluation({scene}, {wrong}, options), Error);
  const StereoEvalMethod missing = ParsePrecomputedMethod("m=" + (tmp / "none_{scene}.pfm").string());
  try {
    RunStereoEvaluation({scene}, {missing}, options);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("none_plane.pfm"), std::string::npos) << e.what();
  }
  WritePfm(tmp / "small.pfm", cv::Mat(5, 5, CV_32FC1, cv::Scalar(1)));
  EXPECT_THROW(RunStereoEvaluation({scene}, {ParsePrecomputedMethod("m=" + (tmp / "small.pfm").string())}, options),
               InputError);
  EXPECT_THROW(RunStereoEvaluation({scene}, {}, options), OptionsError);
  EXPECT_THROW(RunStereoEvaluation({scene}, {wrong, wrong}, options), OptionsError);
}

TEST(StereoEvalRun, ErrorMapRejectsBadInput) {
  const cv::Mat a(4, 4, CV_32FC1, cv::Scalar(1)), b(4, 5, CV_32FC1, cv::Scalar(1));
  EXPECT_THROW(RenderErrorMap(a, b, cv::Mat(), cv::Mat()), Error);
  ErrorMapOptions o;
  o.bad_threshold_px = 0;
  EXPECT_THROW(RenderErrorMap(a, a, cv::Mat(), cv::Mat(), o), OptionsError);
}

// Our metrics on OpenCV's SGBM outputs must reproduce the sgbm / sgbm_3way rows of
// ../shared/data/stereo/BASELINES.md, measured by an independent harness.
// tsukuba: evaluated on all valid GT; cones: on its derived non-occlusion mask.
struct BaselineRow {
  const char* scene;
  stereo::SgbmOptions::Mode mode;
  double bad1, bad2, bad3, avgerr, density;
};

class SgbmBaselineTest : public ::testing::TestWithParam<BaselineRow> {};

TEST_P(SgbmBaselineTest, MatchesPublishedBaseline) {
  const BaselineRow& b = GetParam();
  StereoEvalMethod method;
  method.name = "sgbm";
  method.matcher = [&](const cv::Mat& l, const cv::Mat& r, int max_disp) {
    stereo::SgbmOptions o;
    o.mode = b.mode;
    o.max_disp = max_disp;
    return stereo::ComputeSgbmDisparity(l, r, o);
  };
  StereoEvalOptions options;
  options.progress = false;
  const StereoEvalResult res = RunStereoEvaluation({SharedData(std::string("stereo/") + b.scene)}, {method}, options);
  const StereoMetrics& m = res.rows.at(0).metrics;
  // Same grey conversion and parameters as the harness: the rows agree to their rounding.
  EXPECT_NEAR(m.Bad(1.0), b.bad1, 0.1);
  EXPECT_NEAR(m.Bad(2.0), b.bad2, 0.1);
  EXPECT_NEAR(m.Bad(3.0), b.bad3, 0.1);
  EXPECT_NEAR(m.avg_err_px, b.avgerr, 0.01);
  EXPECT_NEAR(m.density_pct, b.density, 0.1);
}

INSTANTIATE_TEST_SUITE_P(
    Shared, SgbmBaselineTest,
    ::testing::Values(BaselineRow{"tsukuba", stereo::SgbmOptions::Mode::kSgbm, 7.90, 6.42, 4.88, 0.344, 94.0},
                      BaselineRow{"tsukuba", stereo::SgbmOptions::Mode::kThreeWay, 7.43, 5.87, 4.61, 0.323, 93.8},
                      BaselineRow{"cones", stereo::SgbmOptions::Mode::kSgbm, 13.43, 12.56, 12.11, 0.439, 82.3},
                      BaselineRow{"cones", stereo::SgbmOptions::Mode::kThreeWay, 13.58, 12.70, 12.28, 0.477, 82.2}),
    [](const auto& info) {
      return std::string(info.param.scene) +
             (info.param.mode == stereo::SgbmOptions::Mode::kSgbm ? "_sgbm" : "_sgbm3way");
    });

}  // namespace
}  // namespace vitrine::eval
