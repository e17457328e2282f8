#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/synth/render.h"
#include "vitrine/synth/synth_io.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::synth {
namespace {

StereoScene Render(SceneKind kind, int width, int height, const StereoRigSpec& base = {}, TextureMode texture = TextureMode::kRich) {
  SceneOptions so;
  so.kind = kind;
  so.texture = texture;
  so.seed = 3;
  StereoRigSpec rig = base;
  rig.width = width;
  rig.height = height;
  return RenderStereoPair(MakeScene(so), rig, {});
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(q * (v.size() - 1));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// Grey value of the right image at (x, y), linear along x.
double SampleRight(const cv::Mat& grey, double x, int y) {
  const int x0 = static_cast<int>(std::floor(x));
  const double a = x - x0;
  const int x1 = std::min(x0 + 1, grey.cols - 1);
  return (1 - a) * grey.at<float>(y, x0) + a * grey.at<float>(y, x1);
}

struct WarpStats {
  double mean = 0, p95 = 0;
  long pixels = 0;
};

// Warps the right image onto the left with the left GT, on non-occluded pixels
// whose two right neighbours lie on the same surface (no interpolation across edges).
WarpStats WarpError(const StereoScene& s) {
  cv::Mat gl, gr;
  cv::cvtColor(s.left, gl, cv::COLOR_BGR2GRAY);
  cv::cvtColor(s.right, gr, cv::COLOR_BGR2GRAY);
  gl.convertTo(gl, CV_32F);
  gr.convertTo(gr, CV_32F);
  std::vector<double> errors;
  for (int y = 0; y < s.left.rows; ++y) {
    for (int x = 0; x < s.left.cols; ++x) {
      if (!s.nonocc.at<std::uint8_t>(y, x)) continue;
      const double d = s.disparity_left.at<float>(y, x);
      const double xr = x - d;
      const int x0 = static_cast<int>(std::floor(xr)), x1 = std::min(x0 + 1, s.left.cols - 1);
      if (std::abs(s.disparity_right.at<float>(y, x0) - d) > 0.5 || std::abs(s.disparity_right.at<float>(y, x1) - d) > 0.5) continue;
      errors.push_back(std::abs(gl.at<float>(y, x) - SampleRight(gr, xr, y)));
    }
  }
  WarpStats w;
  w.pixels = static_cast<long>(errors.size());
  for (double e : errors) w.mean += e;
  w.mean /= std::max<long>(1, w.pixels);
  w.p95 = Percentile(errors, 0.95);
  return w;
}

TEST(SynthStereo, DisparityWarpsRightOntoLeft) {
  for (SceneKind kind : {SceneKind::kGallery, SceneKind::kOffice, SceneKind::kRoom}) {
    const StereoScene s = Render(kind, 320, 240);
    const WarpStats w = WarpError(s);
    EXPECT_GT(w.pixels, 0.6 * 320 * 240) << ToString(kind);
    EXPECT_LT(w.mean, 1.5) << ToString(kind);
    EXPECT_LT(w.p95, 5.0) << ToString(kind);
    // A wrong disparity (off by 2 px) must give a clearly larger error: the test can fail.
    StereoScene shifted = s;
    shifted.disparity_left = s.disparity_left + 2.0f;
    shifted.disparity_right = s.disparity_right + 2.0f;
    EXPECT_GT(WarpError(shifted).mean, 2.0 * w.mean + 1.0) << ToString(kind);
  }
}

TEST(SynthStereo, RightAndLeftDisparityAgree) {
  const StereoScene s = Render(SceneKind::kGallery, 320, 240);
  std::vector<double> diffs;
  for (int y = 0; y < s.left.rows; ++y) {
    for (int x = 0; x < s.left.cols; ++x) {
      if (!s.nonocc.at<std::uint8_t>(y, x)) continue;
      const double d = s.disparity_left.at<float>(y, x);
      const int xr = static_cast<int>(std::lround(x - d));
      ASSERT_TRUE(std::isfinite(s.disparity_right.at<float>(y, xr)));
      diffs.push_back(std::abs(s.disparity_right.at<float>(y, xr) - d));
    }
  }
  EXPECT_LT(Percentile(diffs, 0.5), 0.01);
  EXPECT_LT(Percentile(diffs, 0.95), 0.3);
}

TEST(SynthStereo, DepthMatchesDisparityAndCalibration) {
  const StereoScene s = Render(SceneKind::kOffice, 200, 150);
  const double fb = s.camera.fx * s.baseline;
  for (const auto& [depth, disp] : {std::pair{s.depth_left, s.disparity_left}, std::pair{s.depth_right, s.disparity_right}}) {
    for (int y = 0; y < depth.rows; ++y) {
      for (int x = 0; x < depth.cols; ++x) {
        const float z = depth.at<float>(y, x);
        ASSERT_TRUE(std::isfinite(z)) << "closed room: every ray hits";
        EXPECT_NEAR(z * disp.at<float>(y, x), fb, 1e-5 * fb);
      }
    }
  }
  const StereoCalibration c = s.Calibration();
  EXPECT_NEAR(-c.BaselineX(), s.baseline, 1e-12);
  EXPECT_DOUBLE_EQ(c.RectifiedFocal(), s.camera.fx);
  // Depth from the left view is metric: the far wall of the office is at most ~8 m away.
  double z_max = 0;
  cv::minMaxLoc(s.depth_left, nullptr, &z_max);
  EXPECT_LT(z_max, 9.0);
  EXPECT_GT(z_max, 4.0);
}

TEST(SynthStereo, MaxDispFillsTheSearchRange) {
  StereoRigSpec rig;
  rig.max_disp = 64;
  const StereoScene s = Render(SceneKind::kGallery, 414, 125, rig);
  const StereoFolderStats st = ComputeStereoStats(s);
  EXPECT_EQ(s.max_disp, 64);
  EXPECT_LT(st.gt_max_px, 64.0);
  double right_max = 0;
  cv::Mat finite = s.disparity_right.clone();
  finite.setTo(0, finite == std::numeric_limits<float>::infinity());
  cv::minMaxLoc(finite, nullptr, &right_max);
  EXPECT_LT(right_max, 64.0);
  EXPECT_GT(st.gt_max_px, 0.85 * 64);
  EXPECT_LT(st.gt_min_px, 0.2 * 64) << "the far wall should give small disparities";
}

TEST(SynthStereo, DeterministicForAnyThreadCount) {
  SceneOptions so;
  so.seed = 11;
  const Scene scene = MakeScene(so);
  StereoRigSpec rig;
  rig.width = 160;
  rig.height = 120;
  RenderOptions one, two;
  one.threads = 1;
  two.threads = 3;
  one.noise_sigma = two.noise_sigma = 1.5;
  one.supersample = two.supersample = 2;
  const StereoScene a = RenderStereoPair(scene, rig, one);
  const StereoScene b = RenderStereoPair(MakeScene(so), rig, two);
  EXPECT_EQ(cv::norm(a.left, b.left, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(a.right, b.right, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(a.nonocc, b.nonocc, cv::NORM_INF), 0);
  EXPECT_EQ(std::memcmp(a.disparity_left.data, b.disparity_left.data, a.disparity_left.total() * 4), 0);
  // A different seed gives a different scene.
  so.seed = 12;
  const StereoScene c = RenderStereoPair(MakeScene(so), rig, one);
  EXPECT_GT(cv::norm(a.left, c.left, cv::NORM_L1), 0);
}

TEST(SynthStereo, PoorTextureHasLessTexture) {
  auto gradient_energy = [](const cv::Mat& bgr) {
    cv::Mat g, gx;
    cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
    g.convertTo(g, CV_32F);
    cv::Sobel(g, gx, CV_32F, 1, 0);
    return cv::mean(cv::abs(gx))[0];
  };
  const StereoScene rich = Render(SceneKind::kRoom, 200, 150, {}, TextureMode::kRich);
  const StereoScene poor = Render(SceneKind::kRoom, 200, 150, {}, TextureMode::kPoor);
  EXPECT_LT(gradient_energy(poor.left), 0.5 * gradient_energy(rich.left));
  // Geometry is the same: only the texture changes.
  EXPECT_EQ(cv::norm(rich.disparity_left, poor.disparity_left, cv::NORM_INF), 0);
}

TEST(SynthStereo, RightExposureDifference) {
  StereoRigSpec rig;
  rig.right_gain = 1.4;
  const StereoScene s = Render(SceneKind::kGallery, 200, 150, rig);
  const StereoScene plain = Render(SceneKind::kGallery, 200, 150);
  EXPECT_EQ(cv::norm(s.left, plain.left, cv::NORM_INF), 0);
  EXPECT_GT(cv::mean(s.right)[0], cv::mean(plain.right)[0] + 5);
  EXPECT_GT(WarpError(s).mean, WarpError(plain).mean + 5);
}

TEST(SynthStereo, WritesTheSharedSceneLayout) {
  testing::TempDir tmp;
  StereoRigSpec rig;
  rig.width = 160;
  rig.height = 120;
  const StereoScene s = Render(SceneKind::kRoom, 160, 120, rig);
  StereoFolderInfo info;
  info.scene = "room";
  info.seed = 3;
  WriteStereoSceneFolder(tmp / "room", s, info);
  const auto meta = nlohmann::json::parse(ReadFile(tmp / "room" / "meta.json"));
  // The fields the shared scenes have.
  for (const char* key : {"scene", "dataset", "width", "height", "left", "right", "gt", "gt_scale", "gt_invalid", "max_disp",
                          "gt_max_px", "gt_valid_pct", "occlusion_mask", "occlusion_mask_origin", "nonocc_pct", "gt_right",
                          "license_note", "notes"}) {
    EXPECT_TRUE(meta.contains(key)) << key;
  }
  EXPECT_EQ(meta["width"], 160);
  EXPECT_EQ(meta["gt"], "gt.pfm");
  EXPECT_EQ(meta["gt_scale"], 1);
  EXPECT_EQ(meta["gt_invalid"], "inf");
  EXPECT_DOUBLE_EQ(meta["gt_valid_pct"].get<double>(), 100.0);
  EXPECT_LT(meta["gt_max_px"].get<double>(), meta["max_disp"].get<double>());
  const cv::Mat gt = ReadDisparity(tmp / "room" / meta["gt"].get<std::string>());
  EXPECT_EQ(cv::norm(gt, s.disparity_left, cv::NORM_INF), 0);
  const cv::Mat gt_right = ReadDisparity(tmp / "room" / meta["gt_right"].get<std::string>());
  EXPECT_EQ(cv::norm(gt_right, s.disparity_right, cv::NORM_INF), 0);
  const cv::Mat mask = ReadImage(tmp / "room" / "nonocc.png", -1);
  EXPECT_EQ(cv::norm(mask, s.nonocc, cv::NORM_INF), 0);
  EXPECT_NEAR(cv::countNonZero(mask) * 100.0 / mask.total(), meta["nonocc_pct"].get<double>(), 0.01);
  const cv::Mat left = ReadImage(tmp / "room" / "left.png", -1);
  EXPECT_EQ(cv::norm(left, s.left, cv::NORM_INF), 0);
  const cv::Mat depth = ReadDepthPng(tmp / "room" / "depth.png");
  EXPECT_LT(cv::norm(depth, s.depth_left, cv::NORM_INF), 0.5 / kTumDepthScale + 1e-6);
  const StereoCalibration c = LoadStereoCalibration(tmp / "room" / "calib.yaml");
  EXPECT_NEAR(-c.BaselineX(), meta["baseline_m"].get<double>(), 1e-9);
  EXPECT_NEAR(c.RectifiedFocal(), meta["focal_px"].get<double>(), 1e-9);
  // Same seed -> bit-identical files.
  WriteStereoSceneFolder(tmp / "again", Render(SceneKind::kRoom, 160, 120, rig), info);
  for (const char* f : {"left.png", "right.png", "gt.pfm", "gt_right.pfm", "nonocc.png", "depth.png", "meta.json", "calib.yaml"}) {
    EXPECT_EQ(ReadFile(tmp / "room" / f), ReadFile(tmp / "again" / f)) << f;
  }
}

TEST(SynthStereo, BadOptionsListEveryProblem) {
  StereoRigSpec rig;
  rig.width = 4;
  rig.baseline = -1;
  rig.max_disp = 0;
  try {
    rig.Check();
    FAIL() << "expected OptionsError";
  } catch (const OptionsError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("width"), std::string::npos) << msg;
    EXPECT_NE(msg.find("baseline"), std::string::npos) << msg;
  }
  RenderOptions ro;
  ro.supersample = 0;
  EXPECT_THROW(ro.Check(), OptionsError);
  EXPECT_THROW(ParseSceneKind("castle"), OptionsError);
  EXPECT_THROW(ParseTextureMode("shiny"), OptionsError);
}

}  // namespace
}  // namespace vitrine::synth
