#include "vitrine/detect/detector.h"

#include <gtest/gtest.h>

#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/classes.h"
#include "vitrine/detect/model_description.h"
#include "vitrine/detect/models.h"
#include "vitrine/eval/detection_eval.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::detect {
namespace {

using vitrine::testing::SharedData;

// The shipped Yolo-Fastest 1.1 (Darknet): fast, and the Darknet import paths.
DetectorOptions SmallModel(float conf = 0.25f) {
  DetectorOptions o = FastModelOptions();
  o.conf_threshold = conf;
  return o;
}

cv::Mat OfficeImage() { return cv::imread(SharedData("detection/coco_val2017_indoor/images/000000555009.jpg").string()); }

bool Has(const std::vector<Detection>& dets, int category_id) {
  for (const auto& d : dets)
    if (d.category_id == category_id) return true;
  return false;
}

TEST(Detector, ShippedModelFindsOfficeObjects) {
  Detector det(SmallModel());
  EXPECT_EQ(det.input_size(), cv::Size(320, 320));
  cv::Mat img = OfficeImage();
  auto dets = det.Detect(img);
  // Image 555009: two monitors, a laptop, keyboards and a mouse (see models/*/meta.json).
  EXPECT_TRUE(Has(dets, 73)) << "laptop";
  EXPECT_TRUE(Has(dets, 72)) << "tv";
  EXPECT_TRUE(Has(dets, 76)) << "keyboard";
  for (const auto& d : dets) {
    EXPECT_GE(d.score, 0.25f);
    EXPECT_GE(d.box.x, 0);
    EXPECT_LE(d.box.x + d.box.width, img.cols + 1e-3);
  }
}

TEST(Detector, LowScoresPassTheDarknetImporter) {
  // Stock OpenCV 4.6 import zeroes class scores <= 0.2; our loader must not.
  DetectorOptions o = SmallModel(0.01f);
  cv::Mat img = OfficeImage();
  auto dets = Detector(o).Detect(img);
  int low = 0;
  for (const auto& d : dets) low += d.score < 0.2f;
  EXPECT_GT(low, 5);

  // Control: the same cfg loaded as is has nothing between 0 and 0.2.
  cv::dnn::Net net = cv::dnn::readNetFromDarknet(o.darknet_cfg.string(), o.darknet_weights.string());
  net.setInput(cv::dnn::blobFromImage(img, 1 / 255.0, cv::Size(320, 320), cv::Scalar(), true, false));
  std::vector<cv::Mat> outs;
  net.forward(outs, net.getUnconnectedOutLayersNames());
  int stock_low = 0;
  for (const cv::Mat& out : outs)
    for (int r = 0; r < out.rows; ++r)
      for (int c = 5; c < out.cols; ++c) {
        float s = out.at<float>(r, c);
        stock_low += (s > 0 && s < 0.2f);
      }
  EXPECT_EQ(stock_low, 0);
}

TEST(Detector, BatchEqualsSingleImages) {
  Detector det(SmallModel(0.1f));
  cv::Mat a = OfficeImage();
  cv::Mat b = cv::imread(SharedData("detection/coco_val2017_indoor/images/000000491008.jpg").string());
  auto batch = det.DetectBatch({a, b});
  ASSERT_EQ(batch.size(), 2u);
  auto sa = det.Detect(a), sb = det.Detect(b);
  ASSERT_EQ(batch[0].size(), sa.size());
  ASSERT_EQ(batch[1].size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) {
    EXPECT_EQ(batch[0][i].class_index, sa[i].class_index);
    EXPECT_NEAR(batch[0][i].score, sa[i].score, 1e-4);
    EXPECT_NEAR(batch[0][i].box.x, sa[i].box.x, 1e-2);
  }
}

TEST(Detector, ClassFilterAndFlipTta) {
  DetectorOptions o = SmallModel();
  o.keep_classes = {0};  // person only
  auto dets = Detector(o).Detect(cv::imread(SharedData("detection/coco_val2017_indoor/images/000000491008.jpg").string()));
  ASSERT_FALSE(dets.empty());
  for (const auto& d : dets) EXPECT_EQ(d.category_id, 1);
  // A mirrored image with flip TTA gives mirrored boxes of the same set.
  o.keep_classes.clear();
  o.flip_tta = true;
  Detector tta(o);
  cv::Mat img = OfficeImage(), mirrored;
  cv::flip(img, mirrored, 1);
  auto d1 = tta.Detect(img), d2 = tta.Detect(mirrored);
  ASSERT_FALSE(d1.empty());
  int matched = 0;
  for (const auto& a : d1)
    for (const auto& b : d2)
      if (a.class_index == b.class_index && std::abs(a.box.x - (img.cols - b.box.x - b.box.width)) < 2 &&
          std::abs(a.box.y - b.box.y) < 2)
        ++matched;
  EXPECT_GE(matched, static_cast<int>(d1.size()) - 1);
}

eval::DetectionEvalResult EvaluateOnSharedImages(DetectorOptions o) {
  const auto dir = SharedData("detection/coco_val2017_indoor");
  eval::CocoDataset gt = eval::ReadCocoDataset(dir / "instances.json");
  o.keep_classes = DefaultClassConfig().ClassIndices(eval::Coco80Categories());
  Detector det(o);
  std::vector<eval::CocoAnnotation> res;
  for (const auto& im : gt.images) {
    for (const Detection& d : det.Detect(cv::imread((dir / "images" / im.file_name).string()))) {
      eval::CocoAnnotation a;
      a.id = static_cast<int64_t>(res.size()) + 1;
      a.image_id = im.id;
      a.category_id = d.category_id;
      a.bbox = {d.box.x, d.box.y, d.box.width, d.box.height};
      a.score = d.score;
      a.area = d.box.area();
      res.push_back(a);
    }
  }
  eval::DetectionEvalOptions eo;
  eo.category_ids = DefaultClassConfig().CategoryIds();
  return eval::EvaluateDetections(gt, res, eo);
}

TEST(Detector, FastModelAccuracyOnSharedCocoImages) {
  // 31 COCO val2017 images, 9 office classes. Measured: AP50 0.509, F1@0.25 0.454
  // (the XL model: 0.650 / 0.542, as pycocotools on its thresh-0 reference file).
  eval::DetectionEvalResult r = EvaluateOnSharedImages(SmallModel(0.001f));
  EXPECT_NEAR(r.stats[1], 0.509, 0.02);
  EXPECT_NEAR(r.overall.f1, 0.454, 0.02);
}

TEST(Detector, AnchorFreeModelsReproduceTheirReferenceAccuracy) {
  // models/*/meta.json (pycocotools on the same images): PicoDet-S 416 AP50 0.748, AP 0.557,
  // F1@0.25 0.546; YOLOX-Nano 416 AP50 0.684, AP 0.487. A wrong decoder, normalisation or
  // letterbox loses far more than the tolerance.
  DetectorOptions pd = ReadModelDescription(DefaultModelDir() / "picodet-s-416");
  pd.conf_threshold = 0.001f;
  eval::DetectionEvalResult p = EvaluateOnSharedImages(pd);
  EXPECT_NEAR(p.stats[1], 0.748, 0.015);
  EXPECT_NEAR(p.stats[0], 0.557, 0.015);
  DetectorOptions yx = DefaultModelOptions();
  yx.conf_threshold = 0.001f;
  yx.input_size = {416, 416};
  eval::DetectionEvalResult y = EvaluateOnSharedImages(yx);
  EXPECT_NEAR(y.stats[1], 0.684, 0.015);
  EXPECT_NEAR(y.stats[0], 0.487, 0.015);
}

TEST(Detector, PerClassThresholds) {
  DetectorOptions o = SmallModel(0.05f);
  const cv::Mat img = OfficeImage();
  const auto all = Detector(o).Detect(img);
  o.class_thresholds.assign(80, 0.05f);
  o.class_thresholds[62] = 1.0f;  // model index 62 = tv (COCO id 72): shut off
  const auto some = Detector(o).Detect(img);
  EXPECT_TRUE(Has(all, 72));
  EXPECT_FALSE(Has(some, 72));
  int others_all = 0, others_some = 0;
  for (const auto& d : all) others_all += d.category_id != 72;
  for (const auto& d : some) others_some += d.category_id != 72;
  EXPECT_EQ(others_all, others_some);
  o.class_thresholds.resize(20);
  EXPECT_THROW(Detector{o}, OptionsError);
  o.class_thresholds.assign(80, 1.5f);
  EXPECT_THROW(Detector{o}, OptionsError);
}

TEST(Detector, BadInputsAreInputErrors) {
  testing::TempDir tmp;
  DetectorOptions o = SmallModel();
  o.darknet_weights = tmp / "missing.weights";
  EXPECT_THROW(Detector{o}, InputError);
  // Truncated weights.
  std::string w = ReadFile(SmallModel().darknet_weights);
  WriteFileAtomically(tmp / "cut.weights", w.substr(0, w.size() / 3));
  o.darknet_weights = tmp / "cut.weights";
  EXPECT_THROW(Detector{o}, InputError);
  // Not a cfg.
  WriteFileAtomically(tmp / "x.cfg", "hello\n");
  DetectorOptions o2 = SmallModel();
  o2.darknet_cfg = tmp / "x.cfg";
  EXPECT_THROW(Detector{o2}, InputError);
  DetectorOptions o3;
  o3.onnx = tmp / "x.cfg";
  EXPECT_THROW(Detector{o3}, InputError);
  Detector det(SmallModel());
  EXPECT_THROW(det.Detect(cv::Mat()), InputError);
  DetectorOptions bad = SmallModel();
  bad.input_size = {300, 300};
  EXPECT_THROW(Detector{bad}, OptionsError);
}

}  // namespace
}  // namespace vitrine::detect
