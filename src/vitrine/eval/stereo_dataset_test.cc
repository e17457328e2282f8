#include "vitrine/eval/stereo_dataset.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/eval/stereo_metrics.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::eval {
namespace {

using nlohmann::json;
using vitrine::testing::SharedData;
using vitrine::testing::TempDir;
constexpr float kInf = std::numeric_limits<float>::infinity();

void WriteText(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
}

// A 12x8 scene: textured images, PNG GT scale 4 (stored 40 = 10 px, 0 = no GT).
json WritePngScene(const fs::path& dir, bool with_mask = false) {
  fs::create_directories(dir);
  cv::Mat img(8, 12, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::imwrite((dir / "left.png").string(), img);
  cv::imwrite((dir / "right.png").string(), img);
  cv::Mat gt(8, 12, CV_8UC1, cv::Scalar(40));
  gt.at<uchar>(0, 0) = 0;
  gt.at<uchar>(2, 3) = 41;
  cv::imwrite((dir / "gt.png").string(), gt);
  json meta = {{"scene", "x"}, {"width", 12}, {"height", 8}, {"left", "left.png"}, {"right", "right.png"},
               {"gt", "gt.png"}, {"gt_scale", 4}, {"gt_invalid", 0}, {"max_disp", 16}};
  if (with_mask) {
    cv::Mat mask(8, 12, CV_8UC1, cv::Scalar(255));
    mask.colRange(0, 3).setTo(0);
    cv::imwrite((dir / "nonocc.png").string(), mask);
    meta["occlusion_mask"] = "nonocc.png";
  } else {
    meta["occlusion_mask"] = nullptr;
  }
  WriteText(dir / "meta.json", meta.dump(2));
  return meta;
}

// Expects InputError whose message names `file`.
template <typename F>
void ExpectInputErrorNaming(F&& f, const std::string& file) {
  try {
    f();
    ADD_FAILURE() << "no InputError (expected one naming " << file << ")";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
  }
}

TEST(StereoDataset, ReadsPngGroundTruthWithScaleAndInvalidValue) {
  TempDir tmp;
  WritePngScene(tmp / "s1");
  const StereoScene s = ReadStereoScene(tmp / "s1");
  EXPECT_EQ(s.name, "s1");
  EXPECT_EQ(s.max_disp, 16);
  ASSERT_EQ(s.gt.type(), CV_32FC1);
  EXPECT_TRUE(std::isinf(s.gt.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(s.gt.at<float>(1, 1), 10.0f);
  EXPECT_FLOAT_EQ(s.gt.at<float>(2, 3), 10.25f);
  EXPECT_TRUE(s.nonocc.empty());
  EXPECT_EQ(s.MaskName(), "all");
  EXPECT_EQ(cv::countNonZero(s.EvaluationMask()), 12 * 8 - 1);
  // gt_scale is what makes metrics right: an estimate of 10 px is exact.
  cv::Mat d(8, 12, CV_32FC1, cv::Scalar(10.0f));
  const StereoMetrics m = ComputeStereoMetrics(d, s.gt, s.EvaluationMask());
  EXPECT_DOUBLE_EQ(m.Bad(0.5), 0.0);
  EXPECT_NEAR(m.avg_err_px, 0.25 / 95, 1e-12);
}

TEST(StereoDataset, NonOccMaskRestrictsEvaluation) {
  TempDir tmp;
  WritePngScene(tmp / "s", true);
  const StereoScene s = ReadStereoScene(tmp / "s");
  ASSERT_FALSE(s.nonocc.empty());
  EXPECT_EQ(s.MaskName(), "nonocc");
  EXPECT_EQ(cv::countNonZero(s.EvaluationMask()), 9 * 8);  // columns 0..2 masked (incl. the no-GT pixel)
}

TEST(StereoDataset, ReadsPfmGroundTruthWithInfAndDefaults) {
  // The synthetic-scene style: gt.pfm, gt_scale 1, few meta fields.
  TempDir tmp;
  const fs::path dir = tmp / "synth_plane";
  fs::create_directories(dir);
  cv::Mat img(6, 10, CV_8UC1);
  cv::randu(img, 0, 255);
  cv::imwrite((dir / "left.png").string(), img);
  cv::imwrite((dir / "right.png").string(), img);
  cv::Mat gt(6, 10, CV_32FC1, cv::Scalar(3.5f));
  gt.at<float>(5, 9) = kInf;
  WritePfm(dir / "gt.pfm", gt);
  WriteText(dir / "meta.json", R"({"gt": "gt.pfm", "gt_scale": 1, "gt_invalid": "inf", "max_disp": 8})");
  StereoScene s = ReadStereoScene(dir);
  EXPECT_FLOAT_EQ(s.gt.at<float>(0, 0), 3.5f);
  EXPECT_TRUE(std::isinf(s.gt.at<float>(5, 9)));
  EXPECT_EQ(cv::countNonZero(s.EvaluationMask()), 59);
  // No gt entry, no scale, no max_disp: gt.pfm found, scale 1, max_disp from the GT.
  WriteText(dir / "meta.json", "{}");
  s = ReadStereoScene(dir);
  EXPECT_FLOAT_EQ(s.gt.at<float>(0, 0), 3.5f);
  EXPECT_EQ(s.max_disp, 4);
}

TEST(StereoDataset, SixteenBitPngGroundTruth) {
  TempDir tmp;
  const fs::path p = tmp / "gt16.png";
  cv::Mat raw(2, 2, CV_16UC1, cv::Scalar(256 * 30));
  raw.at<uint16_t>(0, 1) = 0;
  cv::imwrite(p.string(), raw);
  const cv::Mat gt = ReadGroundTruthDisparity(p, 256, 0);
  EXPECT_FLOAT_EQ(gt.at<float>(0, 0), 30.0f);
  EXPECT_TRUE(std::isinf(gt.at<float>(0, 1)));
}

TEST(StereoDataset, ReportsBadFilesByName) {
  TempDir tmp;
  const fs::path dir = tmp / "s";
  json meta = WritePngScene(dir);
  // Missing meta.json.
  fs::remove(dir / "meta.json");
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "meta.json");
  // Malformed JSON.
  WriteText(dir / "meta.json", "{\"gt\": ");
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "meta.json");
  // Wrong field types.
  json m = meta;
  m["max_disp"] = 12.5;
  WriteText(dir / "meta.json", m.dump());
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "meta.json");
  m = meta;
  m["gt_scale"] = "four";
  WriteText(dir / "meta.json", m.dump());
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "meta.json");
  m = meta;
  m.erase("gt_scale");  // a PNG GT needs its scale
  WriteText(dir / "meta.json", m.dump());
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "gt_scale");
  // A named file that is missing.
  m = meta;
  m["gt"] = "nope.png";
  WriteText(dir / "meta.json", m.dump());
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "nope.png");
  // Corrupt image.
  WriteText(dir / "meta.json", meta.dump());
  WriteText(dir / "right.png", "this is not a png");
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "right.png");
}

TEST(StereoDataset, RejectsSizeMismatches) {
  TempDir tmp;
  const fs::path dir = tmp / "s";
  const json meta = WritePngScene(dir, true);
  cv::Mat small(8, 11, CV_8UC3, cv::Scalar(1, 2, 3));
  const cv::Mat left = cv::imread((dir / "left.png").string(), cv::IMREAD_UNCHANGED);
  cv::imwrite((dir / "right.png").string(), small);
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "right.png");
  cv::imwrite((dir / "right.png").string(), left);
  cv::imwrite((dir / "gt.png").string(), cv::Mat(7, 12, CV_8UC1, cv::Scalar(4)));
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "gt.png");
  cv::imwrite((dir / "gt.png").string(), cv::Mat(8, 12, CV_8UC1, cv::Scalar(4)));
  cv::imwrite((dir / "nonocc.png").string(), cv::Mat(8, 13, CV_8UC1, cv::Scalar(255)));
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "nonocc.png");
  cv::imwrite((dir / "nonocc.png").string(), cv::Mat(8, 12, CV_8UC1, cv::Scalar(255)));
  EXPECT_NO_THROW(ReadStereoScene(dir));
  json m = meta;
  m["width"] = 13;  // meta.json disagrees with the images
  WriteText(dir / "meta.json", m.dump());
  ExpectInputErrorNaming([&] { ReadStereoScene(dir); }, "left.png");
}

TEST(StereoDataset, RejectsNegativeOrMultiChannelGroundTruth) {
  TempDir tmp;
  cv::Mat neg(2, 2, CV_32FC1, cv::Scalar(1.0f));
  neg.at<float>(1, 0) = -2.0f;
  WritePfm(tmp / "neg.pfm", neg);
  ExpectInputErrorNaming([&] { ReadGroundTruthDisparity(tmp / "neg.pfm", 1, kInf); }, "neg.pfm");
  cv::imwrite((tmp / "rgb.png").string(), cv::Mat(2, 2, CV_8UC3, cv::Scalar(1, 1, 1)));
  ExpectInputErrorNaming([&] { ReadGroundTruthDisparity(tmp / "rgb.png", 1, 0); }, "rgb.png");
  ExpectInputErrorNaming([&] { ReadGroundTruthDisparity(tmp / "missing.pfm", 1, kInf); }, "missing.pfm");
}

TEST(StereoDataset, FindsScenesInFolders) {
  TempDir tmp;
  WritePngScene(tmp / "set" / "scene10");
  WritePngScene(tmp / "set" / "scene2");
  fs::create_directories(tmp / "set" / "not_a_scene");
  const auto found = FindStereoScenes({tmp / "set", tmp / "set" / "scene10" / "meta.json"});
  ASSERT_EQ(found.size(), 3u);
  EXPECT_EQ(found[0].filename(), "scene2");
  EXPECT_EQ(found[1].filename(), "scene10");
  EXPECT_EQ(found[2].filename(), "scene10");
  ExpectInputErrorNaming([&] { FindStereoScenes({tmp / "set" / "not_a_scene"}); }, "not_a_scene");
  ExpectInputErrorNaming([&] { FindStereoScenes({tmp / "nowhere"}); }, "nowhere");
}

TEST(StereoDataset, ReadsSharedScenesAsDocumented) {
  // meta.json states gt_valid_pct and nonocc_pct: our decoding must agree.
  const StereoScene cones = ReadStereoScene(SharedData("stereo/cones"));
  EXPECT_EQ(cones.name, "cones");
  EXPECT_EQ(cones.left.size(), cv::Size(450, 375));
  EXPECT_EQ(cones.max_disp, 60);
  ASSERT_FALSE(cones.gt_right.empty());
  const double n = 450.0 * 375.0;
  EXPECT_NEAR(100.0 * cv::countNonZero(cones.gt != kInf) / n, 96.78, 0.01);
  EXPECT_NEAR(100.0 * cv::countNonZero(cones.EvaluationMask()) / n, 85.07, 0.01);
  double mx = 0;
  cv::minMaxLoc(cones.gt, nullptr, &mx, nullptr, nullptr, cones.gt != kInf);
  EXPECT_DOUBLE_EQ(mx, 55.0);

  const StereoScene teddy_h = ReadStereoScene(SharedData("stereo/teddy_h"));
  EXPECT_EQ(teddy_h.gt.size(), cv::Size(900, 750));
  EXPECT_TRUE(teddy_h.gt_right.empty());
  EXPECT_EQ(teddy_h.MaskName(), "all");
  EXPECT_NEAR(100.0 * cv::countNonZero(teddy_h.EvaluationMask()) / (900.0 * 750.0), 97.67, 0.01);
  cv::minMaxLoc(teddy_h.gt, nullptr, &mx, nullptr, nullptr, teddy_h.EvaluationMask());
  EXPECT_NEAR(mx, 106.0, 0.5);
}

}  // namespace
}  // namespace vitrine::eval
