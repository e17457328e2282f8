#include "vitrine/detect/model_description.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/models.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::detect {
namespace {

using vitrine::testing::TempDir;

std::string ErrorOf(const std::string& text, const TempDir& dir) {
  try {
    ParseModelDescription(text, dir / "model.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ModelDescription, ShippedDescriptionsLoad) {
  const DetectorOptions yx = ReadModelDescription(DefaultModelDir() / "yolox-nano");
  EXPECT_EQ(yx.model_name, "yolox-nano-640");
  EXPECT_EQ(yx.layout, OutputLayout::kYoloX);
  EXPECT_EQ(yx.resize, ResizeMode::kLetterboxTopLeft);
  EXPECT_EQ(yx.input_size, cv::Size(640, 640));
  EXPECT_FALSE(yx.normalisation.swap_rb);
  EXPECT_DOUBLE_EQ(yx.normalisation.scale, 1.0);
  EXPECT_EQ(yx.strides, (std::vector<int>{8, 16, 32}));

  const DetectorOptions pd = ReadModelDescription(DefaultModelDir() / "picodet-s-416" / "model.json");
  EXPECT_EQ(pd.layout, OutputLayout::kPicoDet);
  EXPECT_EQ(pd.normalisation.interpolation, cv::INTER_CUBIC);
  EXPECT_NEAR(pd.normalisation.std[2], 0.225, 1e-12);
  EXPECT_EQ(pd.reg_max, 7);

  const DetectorOptions yf = FastModelOptions();
  EXPECT_EQ(yf.layout, OutputLayout::kDarknet);
  EXPECT_FALSE(yf.darknet_weights.empty());
  EXPECT_EQ(DefaultModelOptions().model_name, "yolox-nano-640");
}

TEST(ModelDescription, MissingAndMistypedFieldsAreNamed) {
  TempDir tmp;
  WriteFileAtomically(tmp / "m.onnx", "x");
  const std::string ok = R"("name": "m", "onnx": "m.onnx", "decoder": "yolox")";
  EXPECT_EQ(ErrorOf("{" + ok + "}", tmp), "");
  EXPECT_NE(ErrorOf("{", tmp).find("not valid JSON"), std::string::npos);
  EXPECT_NE(ErrorOf("[1]", tmp).find("JSON object"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"onnx": "m.onnx", "decoder": "yolox"})", tmp).find("\"name\" is missing"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"name": "m", "onnx": "gone.onnx", "decoder": "yolox"})", tmp).find("gone.onnx"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"name": "m", "onnx": "m.onnx", "decoder": "ssd"})", tmp).find("\"decoder\""), std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "input": {"width": 100}})", tmp).find("multiples of 32"), std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "input": {"width": "640"}})", tmp).find("\"input.width\" must be an integer"),
            std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "input": {"std": [1, 0, 1]}})", tmp).find("\"input.std\""), std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "input": {"resize": "crop"}})", tmp).find("\"input.resize\""), std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "strides": [8, -1]})", tmp).find("\"strides\""), std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "num_classes": 20})", tmp).find("\"num_classes\" is 20 but the class list has 80"),
            std::string::npos);
  EXPECT_NE(ErrorOf("{" + ok + R"(, "score_threshold": 2})", tmp).find("\"score_threshold\""), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"name": "m", "onnx": "m.onnx", "darknet": {}, "decoder": "yolox"})", tmp).find("exactly one"),
            std::string::npos);
  // Errors name the description file.
  EXPECT_NE(ErrorOf("{}", tmp).find((tmp / "model.json").string()), std::string::npos);
}

TEST(ModelDescription, ResolveModelPicksTheDescriptionBesideAnOnnx) {
  const auto dir = DefaultModelDir() / "yolox-nano";
  const DetectorOptions o = ResolveModel("", "", (dir / "yolox_nano.onnx").string());
  EXPECT_EQ(o.layout, OutputLayout::kYoloX);
  EXPECT_EQ(o.model_name, "yolox-nano-640");
  EXPECT_EQ(ResolveModel(dir.string(), "", "").model_name, "yolox-nano-640");
  EXPECT_EQ(ResolveModel("", "", "").model_name, DefaultModelOptions().model_name);
  EXPECT_THROW(ResolveModel(dir.string(), "", (dir / "yolox_nano.onnx").string()), OptionsError);
  EXPECT_THROW(ResolveModel("some.cfg", "", ""), OptionsError);
  EXPECT_THROW(ResolveModel("", "w.weights", ""), OptionsError);
}

TEST(ModelDescription, BadModelFilesNameTheFile) {
  TempDir tmp;
  const auto dir = DefaultModelDir() / "yolox-nano";
  const std::string onnx = ReadFile(dir / "yolox_nano.onnx");
  // Truncated ONNX.
  WriteFileAtomically(tmp / "cut.onnx", onnx.substr(0, onnx.size() / 2));
  WriteFileAtomically(tmp / "cut.json", R"({"name": "cut", "onnx": "cut.onnx", "decoder": "yolox", "input": {"width": 416}})");
  try {
    Detector d(ReadModelDescription(tmp / "cut.json"));
    FAIL() << "a truncated model loaded";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.onnx"), std::string::npos) << e.what();
  }
  // A real model described with a decoder whose layout it does not have.
  std::filesystem::copy_file(dir / "yolox_nano.onnx", tmp / "yx.onnx");
  WriteFileAtomically(tmp / "wrong.json", R"({"name": "w", "onnx": "yx.onnx", "decoder": "picodet", "input": {"width": 416}})");
  cv::Mat img(240, 320, CV_8UC3, cv::Scalar(90, 120, 150));
  try {
    Detector d(ReadModelDescription(tmp / "wrong.json"));
    d.Detect(img);
    FAIL() << "a YOLOX model decoded as PicoDet";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("wrong.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("PicoDet"), std::string::npos) << e.what();
  }
  // Wrong class count: a names file with 20 classes for an 80-class head.
  std::string names;
  for (int i = 0; i < 20; ++i) names += "c" + std::to_string(i) + "\n";
  WriteFileAtomically(tmp / "voc.names", names);
  WriteFileAtomically(tmp / "voc.json",
                      R"({"name": "v", "onnx": "yx.onnx", "decoder": "yolox", "names": "voc.names", "input": {"width": 416}})");
  try {
    Detector d(ReadModelDescription(tmp / "voc.json"));
    d.Detect(img);
    FAIL() << "80-class head read as 20 classes";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("voc.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("20 classes"), std::string::npos) << e.what();
  }
}

TEST(ModelDescription, FittedThresholdsApplyToTheirModelOnly) {
  ClassConfig cfg = DefaultClassConfig();
  ModelThresholds t;
  t.default_threshold = 0.3f;
  t.per_class[1] = 0.5f;  // person
  cfg.score_thresholds["yolox-nano-640"] = t;
  DetectorOptions o = DefaultModelOptions();
  DetectorOptions resized = o;
  resized.input_size = {416, 416};
  EXPECT_FALSE(ApplyFittedThresholds(resized, cfg));  // fitted at 640
  EXPECT_TRUE(resized.class_thresholds.empty());
  ASSERT_TRUE(ApplyFittedThresholds(o, cfg));
  ASSERT_EQ(o.class_thresholds.size(), 80u);
  EXPECT_FLOAT_EQ(o.class_thresholds[0], 0.5f);
  EXPECT_FLOAT_EQ(o.class_thresholds[56], 0.3f);  // chair: the default
  DetectorOptions other = FastModelOptions();
  EXPECT_FALSE(ApplyFittedThresholds(other, cfg));
  EXPECT_TRUE(other.class_thresholds.empty());
}

}  // namespace
}  // namespace vitrine::detect
