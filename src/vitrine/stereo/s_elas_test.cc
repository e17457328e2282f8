#include "vitrine/stereo/s_elas.h"

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/stereo/s_elas_testing.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::stereo {
namespace {

using vitrine::testing::SharedData;
using vitrine::testing::TempDir;

SElasOptions Preset(const char* name, int disp_max, int threads = 1) {
  SElasOptions o = SElasPreset(name);
  o.disp_max = disp_max;
  o.threads = threads;
  return o;
}

testing::SyntheticPair Layered() {
  return testing::MakeLayeredPair({200, 120}, cv::Rect(90, 30, 60, 50), 6, 20, 3);
}

TEST(SElas, DensePresetIsFullyDenseAndAccurate) {
  const auto pair = Layered();
  const SElasResult r = ComputeSElas(pair.left, pair.right, Preset("dense", 31));
  EXPECT_EQ(testing::Density(r.left), 100.0);
  // Away from the left border (no match possible there) nearly every pixel is right.
  EXPECT_LT(testing::BadPercent(r.left, pair.gt, 1.0, cv::Rect(24, 0, 176, 120)), 2.0);
  EXPECT_TRUE(r.warnings.empty());
}

TEST(SElas, RoboticsPresetIsSparseButConfident) {
  const auto pair = Layered();
  const SElasResult r = ComputeSElas(pair.left, pair.right, Preset("robotics", 31));
  const double density = testing::Density(r.left);
  EXPECT_GT(density, 70.0);
  EXPECT_LT(density, 100.0);
  long wrong = 0, valid = 0;
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 200; ++u)
      if (std::isfinite(r.left(v, u))) ++valid, wrong += std::abs(r.left(v, u) - pair.gt(v, u)) > 1;
  EXPECT_LT(double(wrong) / valid, 0.01);
}

TEST(SElas, BitIdenticalForAnyThreadCount) {
  const auto pair = testing::MakePair({180, 100}, [](int u, int v) { return 4.f + 0.06f * u + 0.02f * v; }, 9);
  for (const char* preset : {"robotics", "dense"}) {
    SElasOptions o = Preset(preset, 31, 1);
    o.compute_right = true;
    const SElasResult a = ComputeSElas(pair.left, pair.right, o);
    for (int threads : {2, 3, 8}) {
      o.threads = threads;
      const SElasResult b = ComputeSElas(pair.left, pair.right, o);
      ASSERT_EQ(0, std::memcmp(a.left.data, b.left.data, a.left.total() * sizeof(float))) << preset << " " << threads;
      ASSERT_EQ(0, std::memcmp(a.right.data, b.right.data, a.right.total() * sizeof(float))) << preset << " " << threads;
    }
  }
}

TEST(SElas, SimdKernelsGiveTheSameResult) {
  const auto pair = Layered();
  const SimdLevel original = ActiveSimdLevel();
  SetSimdLevel(SimdLevel::kScalar);
  const SElasResult a = ComputeSElas(pair.left, pair.right, Preset("robotics", 31, 2));
  SetSimdLevel(original);
  const SElasResult b = ComputeSElas(pair.left, pair.right, Preset("robotics", 31, 2));
  EXPECT_EQ(0, std::memcmp(a.left.data, b.left.data, a.left.total() * sizeof(float)));
}

TEST(SElas, MatcherObjectReusesBuffersWithoutChangingResults) {
  const auto a = Layered();
  const auto b = testing::MakePair({200, 120}, [](int u, int) { return 3.f + 0.05f * u; }, 5);
  const SElasOptions o = Preset("robotics", 31, 2);
  SElasMatcher matcher(o);
  for (const auto* p : {&a, &b, &a}) {
    const SElasResult x = matcher.Compute(p->left, p->right);
    const SElasResult y = ComputeSElas(p->left, p->right, o);
    ASSERT_EQ(0, std::memcmp(x.left.data, y.left.data, x.left.total() * sizeof(float)));
  }
}

TEST(SElas, ManyThreadsRace) {
  // Run under -DVITRINE_TSAN=ON to check for data races (every parallel stage runs).
  const auto pair = Layered();
  SElasOptions o = Preset("dense", 31, 4);
  o.compute_right = true;
  o.msrcr = true;
  const SElasResult r = ComputeSElas(pair.left, pair.right, o);
  EXPECT_EQ(testing::Density(r.left), 100.0);
}

TEST(SElas, TexturelessInputFallsBackWithAWarning) {
  const cv::Mat flat(60, 90, CV_8UC1, cv::Scalar(120));
  const SElasResult dense = ComputeSElas(flat, flat, Preset("dense", 15));
  EXPECT_FALSE(dense.warnings.empty());
  EXPECT_EQ(dense.left.size(), flat.size());
  EXPECT_EQ(testing::Density(dense.left), 100.0);
  const SElasResult sparse = ComputeSElas(flat, flat, Preset("robotics", 15));
  EXPECT_FALSE(sparse.warnings.empty());
  EXPECT_EQ(sparse.left.size(), flat.size());
}

TEST(SElas, FewSupportsUseTheFallbackPrior) {
  // Texture only in a small patch: a handful of supports at most, still an answer there.
  auto pair = testing::MakePair({120, 80}, [](int, int) { return 5.f; }, 4);
  cv::Mat mask(pair.left.size(), CV_8UC1, cv::Scalar(0));
  mask(cv::Rect(50, 30, 12, 12)).setTo(255);
  pair.left.setTo(100, ~mask);
  pair.right.setTo(100, ~mask);
  SElasOptions o = Preset("dense", 15);
  o.support.step = 8;
  const SElasResult r = ComputeSElas(pair.left, pair.right, o);
  ASSERT_LT(r.supports.size(), 3u);
  EXPECT_FALSE(r.warnings.empty());
  EXPECT_EQ(testing::Density(r.left), 100.0);
  EXPECT_NEAR(r.left(36, 56), 5.f, 1.f);
}

TEST(SElas, DetectsNonRectifiedInput) {
  const cv::Mat l = ReadImage(SharedData("stereo/cones/left.png"), cv::IMREAD_GRAYSCALE);
  const cv::Mat r = ReadImage(SharedData("stereo/cones/right.png"), cv::IMREAD_GRAYSCALE);
  const RectificationReport ok = CheckRectification(l, r);
  EXPECT_TRUE(ok.checked);
  EXPECT_TRUE(ok.rectified) << ok.message;
  cv::Mat shifted;
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, 0, 0, 1, 6);  // rows 6 px off
  cv::warpAffine(r, shifted, m, r.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  const RectificationReport bad = CheckRectification(l, shifted);
  EXPECT_FALSE(bad.rectified);
  EXPECT_NEAR(bad.median_dy, 6.0, 1.0);
  SElasOptions o = Preset("robotics", 59);
  const SElasResult res = ComputeSElas(l, shifted, o);
  ASSERT_FALSE(res.warnings.empty());
  EXPECT_NE(res.warnings[0].find("rectified"), std::string::npos);
}

TEST(SElas, RejectsBadInput) {
  const cv::Mat a(40, 60, CV_8UC1, cv::Scalar(1)), b(40, 61, CV_8UC1, cv::Scalar(1));
  EXPECT_THROW(ComputeSElas(a, b, Preset("dense", 15)), InputError);
  EXPECT_THROW(ComputeSElas(cv::Mat(), a, Preset("dense", 15)), InputError);
  EXPECT_THROW(ComputeSElas(cv::Mat(40, 60, CV_32F), cv::Mat(40, 60, CV_32F), Preset("dense", 15)), InputError);
  SElasOptions o = Preset("dense", 15);
  o.dense.beta = -1;
  EXPECT_THROW(ComputeSElas(a, a, o), OptionsError);
}

TEST(SElas, InputChecksNameTheGivenFiles) {
  auto message = [](const cv::Mat& l, const cv::Mat& r, int min_disp) -> std::string {
    SElasOptions o = Preset("dense", 64);
    o.disp_min = min_disp;
    try {
      CheckSElasInputs(l, r, o, "dir/l.png", "dir/r.png");
    } catch (const InputError& e) {
      return e.what();
    }
    return "(accepted)";
  };
  const cv::Mat ok(40, 60, CV_8UC1, cv::Scalar(1)), tiny(1, 1, CV_8UC1, cv::Scalar(1));
  EXPECT_EQ(message(tiny, tiny, 0).rfind("dir/l.png: image too small (1x1)", 0), 0u) << message(tiny, tiny, 0);
  EXPECT_EQ(message(ok, tiny, 0).rfind("dir/r.png:", 0), 0u) << message(ok, tiny, 0);
  EXPECT_EQ(message(ok, cv::Mat(40, 61, CV_8UC1), 0).rfind("dir/r.png: size 61x40 differs", 0), 0u);
  EXPECT_EQ(message(ok, ok, 59).rfind("dir/l.png: too narrow", 0), 0u) << message(ok, ok, 59);
  EXPECT_EQ(message(ok, ok, 0), "(accepted)");
}

TEST(SElasParams, PresetsDiffer) {
  EXPECT_EQ(SElasPreset("middlebury").hole.max_run, SElasPreset("dense").hole.max_run);
  EXPECT_GT(SElasPreset("robotics").hole.max_run, 0);
  EXPECT_EQ(SElasPreset("dense").hole.max_run, 0);
  EXPECT_THROW(SElasPreset("fast"), OptionsError);
}

TEST(SElasParams, SetAndListEveryParameter) {
  SElasOptions o = SElasPreset("robotics");
  SetParamAssignment(o, "support.uniqueness=0.8");
  SetParam(o, "hole.max_run", "12");
  SetParam(o, "msrcr", "true");
  SetParam(o, "beta", "0.05");
  EXPECT_DOUBLE_EQ(o.support.uniqueness, 0.8);
  EXPECT_EQ(o.hole.max_run, 12);
  EXPECT_TRUE(o.msrcr);
  EXPECT_DOUBLE_EQ(o.dense.beta, 0.05);
  // Every listed parameter can be set back from its own text.
  SElasOptions copy = SElasPreset("dense");
  for (const auto& p : ListParams(o)) EXPECT_NO_THROW(SetParam(copy, p.name, p.value)) << p.name;
  for (const auto& [a, b] : [&] {
         std::vector<std::pair<ParamInfo, ParamInfo>> v;
         const auto la = ListParams(o), lb = ListParams(copy);
         for (size_t i = 0; i < la.size(); ++i) v.emplace_back(la[i], lb[i]);
         return v;
       }())
    EXPECT_EQ(a.value, b.value) << a.name;
  EXPECT_THROW(SetParam(o, "no_such_param", "1"), OptionsError);
  EXPECT_THROW(SetParam(o, "speckle_size", "big"), OptionsError);
  EXPECT_THROW(SetParam(o, "msrcr", "maybe"), OptionsError);
  EXPECT_THROW(SetParamAssignment(o, "beta"), OptionsError);
  // Non-finite numbers (std::stod reads "nan" and "inf") and float overflow are refused.
  EXPECT_THROW(SetParam(o, "beta", "nan"), OptionsError);
  EXPECT_THROW(SetParam(o, "descriptor_scale", "inf"), OptionsError);
  EXPECT_THROW(SetParam(o, "speckle_similarity", "1e300"), OptionsError);  // a float
}

TEST(SElasParams, YamlFile) {
  TempDir dir;
  {
    std::ofstream f(dir / "p.yaml");
    f << "preset: robotics\nbeta: 0.04\nspeckle_size: 50\nmsrcr: true\n";
  }
  SElasOptions o = SElasPreset("dense");
  LoadParamsYaml(dir / "p.yaml", o);
  EXPECT_DOUBLE_EQ(o.dense.beta, 0.04);
  EXPECT_EQ(o.speckle_size, 50);
  EXPECT_TRUE(o.msrcr);
  EXPECT_EQ(o.hole.max_run, SElasPreset("robotics").hole.max_run);
  {
    std::ofstream f(dir / "bad.yaml");
    f << "unknown_thing: 3\n";
  }
  EXPECT_THROW(LoadParamsYaml(dir / "bad.yaml", o), InputError);
  {
    std::ofstream f(dir / "broken.yaml");
    f << "beta: [1, 2\n  : :\n";
  }
  EXPECT_THROW(LoadParamsYaml(dir / "broken.yaml", o), InputError);
  EXPECT_THROW(LoadParamsYaml(dir / "missing.yaml", o), InputError);
  // An unknown preset or a list instead of a map is the file's fault (InputError naming it), not a bad option.
  // "%YAML:1.\n   s:4\n   :" makes OpenCV's YAML parser throw std::length_error, not a cv::Exception
  // (found by fuzz/classes_fuzz and fuzz/stereo_calibration_fuzz).
  for (const char* text : {"preset: bogus\n", "preset: [1, 2]\n", "- 1\n- 2\n", "beta: .nan\n", "%YAML:1.\n   s:4\n   :"}) {
    try {
      ParseParamsYaml(text, "params.yaml", o);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("params.yaml", 0), 0u) << e.what();
    }
  }
}

// Read with yaml-cpp: OpenCV's "%YAML:1.0" header, numbers as FileStorage typed them (128.0 is an
// integer parameter's 128), quoted values as text.
TEST(SElasParams, YamlHeaderAndNumbers) {
  SElasOptions o = SElasPreset("dense");
  ParseParamsYaml("%YAML:1.0\n---\ndisp_max: 128.0\nbeta: \"0.04\"\nspeckle_size: +50\nmsrcr: false\n", "p.yaml", o);
  EXPECT_EQ(o.disp_max, 128);
  EXPECT_DOUBLE_EQ(o.dense.beta, 0.04);
  EXPECT_EQ(o.speckle_size, 50);
  EXPECT_FALSE(o.msrcr);
  EXPECT_THROW(ParseParamsYaml("beta:\n", "p.yaml", o), InputError);  // no value
  EXPECT_THROW(ParseParamsYaml("? [a]\n: 1\n", "p.yaml", o), InputError);  // a list as a name
}

// Found by fuzz/stereo_params_fuzz (/work/notes/fuzz_findings/stereo_params_opencv_yaml_hang.yaml):
// OpenCV 4.6's FileStorage YAML parser never returned on this text. Deep nesting is refused before
// yaml-cpp's recursive parser sees it.
TEST(SElasParams, TextThatHungOpenCvAndDeepNestingAreInputErrors) {
  const std::string hang("...-5\ndisp_max: 1e300\nfoo:\0\0\0\0\0\0\0\0\0\n[51\n", 40);
  SElasOptions o;
  for (const std::string& text : {hang, "beta: " + std::string(100000, '{'), std::string(3000, '[') + "1"}) {
    try {
      ParseParamsYaml(text, "params.yaml", o);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("params.yaml", 0), 0u) << e.what();
    }
  }
}

// Accuracy regression on real data: bad-2.0 (no estimate = bad) on the scene's mask.
struct SceneScore {
  double bad2 = 0, density = 0;
};

SceneScore Score(const std::string& scene, const char* preset) {
  const auto dir = SharedData("stereo/" + scene);
  nlohmann::json meta;
  std::ifstream(dir / "meta.json") >> meta;
  const cv::Mat l = ReadImage(dir / "left.png", cv::IMREAD_COLOR), r = ReadImage(dir / "right.png", cv::IMREAD_COLOR);
  const cv::Mat raw = ReadImage(dir / "gt.png", cv::IMREAD_UNCHANGED);
  cv::Mat1f gt;
  raw.convertTo(gt, CV_32F, 1.0 / meta["gt_scale"].get<double>());
  gt.setTo(std::numeric_limits<float>::infinity(), raw == 0);
  if (!meta["occlusion_mask"].is_null())
    gt.setTo(std::numeric_limits<float>::infinity(), ReadImage(dir / "nonocc.png", cv::IMREAD_GRAYSCALE) == 0);
  SElasOptions o = Preset(preset, meta["max_disp"].get<int>(), 2);
  const SElasResult res = ComputeSElas(l, r, o);
  return {testing::BadPercent(res.left, gt, 2.0, cv::Rect(0, 0, gt.cols, gt.rows)), 100 * res.Density()};
}

TEST(SElasAccuracy, ConesDense) {
  const SceneScore s = Score("cones", "dense");  // 2.89 % when this test was written (libelas 4.99)
  EXPECT_LT(s.bad2, 3.3);
  EXPECT_EQ(s.density, 100.0);
}

TEST(SElasAccuracy, TsukubaRobotics) {
  const SceneScore s = Score("tsukuba", "robotics");  // 5.34 % at 97.4 % density (libelas 7.04 at 85.7)
  EXPECT_LT(s.bad2, 5.8);
  EXPECT_GT(s.density, 95.0);
}

}  // namespace
}  // namespace vitrine::stereo
