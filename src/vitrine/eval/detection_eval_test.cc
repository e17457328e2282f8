#include "vitrine/eval/detection_eval.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::eval {
namespace {

using vitrine::testing::SharedData;

const std::vector<int> kNine = {1, 62, 63, 67, 72, 73, 74, 76, 82};

CocoAnnotation Gt(int64_t id, int64_t img, int cat, std::array<double, 4> box, bool crowd = false, double area = -1) {
  CocoAnnotation a;
  a.id = id;
  a.image_id = img;
  a.category_id = cat;
  a.bbox = box;
  a.iscrowd = crowd;
  a.area = area >= 0 ? area : box[2] * box[3];
  return a;
}

CocoAnnotation Det(int64_t img, int cat, std::array<double, 4> box, double score) {
  static int64_t next_id = 1;
  CocoAnnotation d;
  d.id = next_id++;
  d.image_id = img;
  d.category_id = cat;
  d.bbox = box;
  d.score = score;
  d.area = box[2] * box[3];
  return d;
}

CocoDataset MakeGt(std::vector<CocoAnnotation> anns, int num_images = 1) {
  CocoDataset ds;
  for (int i = 1; i <= num_images; ++i) ds.images.push_back({i, "im" + std::to_string(i) + ".jpg", 640, 480});
  ds.categories = {{1, "person", "person"}, {62, "chair", "furniture"}};
  ds.annotations = std::move(anns);
  return ds;
}

void ExpectReference(const std::string& dets_file, const std::string& eval_file) {
  const auto dir = SharedData("detection/coco_val2017_indoor");
  CocoDataset gt = ReadCocoDataset(dir / "instances.json");
  auto dets = ReadCocoResults(dir / "reference" / dets_file);
  auto ref = nlohmann::json::parse(ReadFile(dir / "reference" / eval_file));

  DetectionEvalResult all = EvaluateDetections(gt, dets);
  ASSERT_EQ(all.per_class.size(), 80u);
  for (int i = 0; i < 12; ++i)
    EXPECT_NEAR(all.stats[i], ref["all_stats"][i].get<double>(), 1e-4) << "all-class stat " << CocoStatNames()[i];

  DetectionEvalOptions opt;
  opt.category_ids = kNine;
  DetectionEvalResult nine = EvaluateDetections(gt, dets, opt);
  for (int i = 0; i < 12; ++i)
    EXPECT_NEAR(nine.stats[i], ref["nine_stats"][i].get<double>(), 1e-4) << "9-class stat " << CocoStatNames()[i];
  for (const auto& c : nine.per_class) {
    EXPECT_NEAR(c.ap50, ref["ap50_9"][c.name].get<double>(), 1e-4) << c.name;
    EXPECT_NEAR(c.ap, ref["ap_9"][c.name].get<double>(), 1e-4) << c.name;
  }
}

TEST(DetectionEval, ReproducesPycocotoolsOnSharedReference) {
  ExpectReference("shared_yolo-fastest-1.1-xl_dets.json", "shared_yolo-fastest-1.1-xl_eval.json");
}

TEST(DetectionEval, ReproducesPycocotoolsOnLowThresholdReference) {
  ExpectReference("shared_yolo-fastest-1.1-xl_thresh0_dets.json", "shared_yolo-fastest-1.1-xl_thresh0_eval.json");
}

TEST(DetectionEval, ThresholdedFiguresMatchReferenceReadme) {
  // reference/README.md: 199 GT, 159 detections, TP 97, P 0.610, R 0.487, F1 0.542, mean IoU 0.730.
  const auto dir = SharedData("detection/coco_val2017_indoor");
  CocoDataset gt = ReadCocoDataset(dir / "instances.json");
  auto dets = ReadCocoResults(dir / "reference/shared_yolo-fastest-1.1-xl_dets.json");
  DetectionEvalOptions opt;
  opt.category_ids = kNine;
  opt.score_threshold = 0.25;
  DetectionEvalResult r = EvaluateDetections(gt, dets, opt);
  EXPECT_EQ(r.overall.num_gt, 199);
  EXPECT_EQ(r.overall.num_dets, 159);
  EXPECT_EQ(r.overall.tp, 97);
  EXPECT_NEAR(r.overall.precision, 0.610, 5e-4);
  EXPECT_NEAR(r.overall.recall, 0.487, 5e-4);
  EXPECT_NEAR(r.overall.f1, 0.542, 5e-4);
  EXPECT_NEAR(r.overall.mean_iou, 0.730, 5e-4);
  // Confusion rows sum to GT counts, columns to detection counts.
  const size_t K = kNine.size();
  ASSERT_EQ(r.confusion.size(), K + 1);
  for (size_t k = 0; k < K; ++k) {
    int row = 0, col = 0;
    for (size_t j = 0; j <= K; ++j) row += r.confusion[k][j], col += r.confusion[j][k];
    EXPECT_EQ(row, r.per_class[k].counts.num_gt);
    EXPECT_EQ(col, r.per_class[k].counts.num_dets);
    EXPECT_EQ(r.confusion[k][k], r.per_class[k].counts.tp);
  }
}

TEST(DetectionEval, PerfectDetectionScoresOne) {
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {10, 10, 100, 200})});
  DetectionEvalResult r = EvaluateDetections(gt, {Det(1, 1, {10, 10, 100, 200}, 0.9)});
  EXPECT_DOUBLE_EQ(r.stats[0], 1.0);
  EXPECT_DOUBLE_EQ(r.stats[1], 1.0);
  EXPECT_DOUBLE_EQ(r.stats[8], 1.0);
  EXPECT_DOUBLE_EQ(r.stats[3], -1.0);  // no small objects
  EXPECT_DOUBLE_EQ(r.stats[5], 1.0);   // large
  EXPECT_EQ(r.per_class[1].ap, -1.0);  // chair: no GT
  EXPECT_EQ(r.overall.tp, 1);
  EXPECT_DOUBLE_EQ(r.overall.f1, 1.0);
}

TEST(DetectionEval, HigherScoredFalsePositiveHalvesPrecision) {
  // Ranked: FP (0.9) then TP (0.8): precision at recall 1 is 1/2, so all 101 points are 0.5.
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {10, 10, 100, 200})});
  DetectionEvalResult r =
      EvaluateDetections(gt, {Det(1, 1, {300, 300, 50, 50}, 0.9), Det(1, 1, {10, 10, 100, 200}, 0.8)});
  EXPECT_NEAR(r.stats[1], 0.5, 1e-12);
  EXPECT_NEAR(r.stats[0], 0.5, 1e-12);
  // AR@1 only sees the top detection (the FP).
  EXPECT_DOUBLE_EQ(r.stats[6], 0.0);
  EXPECT_DOUBLE_EQ(r.stats[7], 1.0);
  // Reversed ranking: AP = 1.
  DetectionEvalResult r2 =
      EvaluateDetections(gt, {Det(1, 1, {300, 300, 50, 50}, 0.5), Det(1, 1, {10, 10, 100, 200}, 0.8)});
  EXPECT_NEAR(r2.stats[1], 1.0, 1e-12);
  EXPECT_EQ(r2.overall.tp, 1);
  EXPECT_EQ(r2.overall.fp, 1);
  EXPECT_NEAR(r2.overall.precision, 0.5, 1e-12);
}

TEST(DetectionEval, IouThresholdsCountSeparately) {
  // IoU 0.62: a match at 0.50, 0.55, 0.60 only -> AP = 3/10, AP50 = 1, AP75 = 0.
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 100, 100})});
  DetectionEvalResult r = EvaluateDetections(gt, {Det(1, 1, {0, 0, 62, 100}, 0.7)});
  EXPECT_NEAR(r.stats[0], 0.3, 1e-12);
  EXPECT_NEAR(r.stats[1], 1.0, 1e-12);
  EXPECT_NEAR(r.stats[2], 0.0, 1e-12);
  EXPECT_NEAR(r.per_class[0].counts.mean_iou, 0.62, 1e-12);
}

TEST(DetectionEval, CrowdRegionsAbsorbDetections) {
  // Two detections inside a crowd region are ignored (not false positives); IoU with crowd = inter / det area.
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 50, 100}), Gt(2, 1, 1, {200, 0, 300, 300}, /*crowd=*/true)});
  EXPECT_DOUBLE_EQ(BoxIou({210, 10, 20, 20}, {200, 0, 300, 300}, true), 1.0);
  DetectionEvalResult r = EvaluateDetections(
      gt, {Det(1, 1, {210, 10, 20, 20}, 0.95), Det(1, 1, {250, 50, 40, 40}, 0.9), Det(1, 1, {0, 0, 50, 100}, 0.5)});
  EXPECT_NEAR(r.stats[1], 1.0, 1e-12);
  // The thresholded figures leave crowd out: the two crowd detections are FPs there.
  EXPECT_EQ(r.overall.num_gt, 1);
  EXPECT_EQ(r.overall.tp, 1);
  EXPECT_EQ(r.overall.fp, 2);
}

TEST(DetectionEval, AreaRangesUseAnnotationArea) {
  // bbox 40x40 = 1600 (medium) but segment area 900 (small): pycocotools bins by the annotation area.
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 40, 40}, false, 900)});
  DetectionEvalResult r = EvaluateDetections(gt, {Det(1, 1, {0, 0, 40, 40}, 0.9)});
  EXPECT_DOUBLE_EQ(r.stats[3], 1.0);  // small: the GT, matched
  // medium: GT ignored, npig = 0 -> undefined.
  EXPECT_DOUBLE_EQ(r.stats[4], -1.0);
}

TEST(DetectionEval, MaxDetsLimitsRecall) {
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 50, 50}), Gt(2, 1, 1, {100, 100, 50, 50})});
  DetectionEvalResult r = EvaluateDetections(gt, {Det(1, 1, {0, 0, 50, 50}, 0.9), Det(1, 1, {100, 100, 50, 50}, 0.8)});
  EXPECT_DOUBLE_EQ(r.stats[6], 0.5);
  EXPECT_DOUBLE_EQ(r.stats[7], 1.0);
}

TEST(DetectionEval, GreedyMatchingTakesBestIouAndCountsConfusion) {
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 100, 100}), Gt(2, 1, 1, {50, 0, 100, 100}), Gt(3, 1, 62, {300, 300, 80, 80})});
  // The top detection overlaps both persons; it takes the one of higher IoU (id 2); the second takes id 1.
  // A "person" detection on the chair is a class confusion.
  auto dets = std::vector<CocoAnnotation>{Det(1, 1, {45, 0, 100, 100}, 0.9), Det(1, 1, {0, 0, 100, 100}, 0.8),
                                          Det(1, 1, {300, 300, 80, 80}, 0.7)};
  DetectionEvalResult r = EvaluateDetections(gt, dets);
  EXPECT_EQ(r.per_class[0].counts.tp, 2);
  EXPECT_EQ(r.per_class[0].counts.fp, 1);
  EXPECT_EQ(r.per_class[1].counts.fn, 1);
  EXPECT_EQ(r.confusion[1][0], 1);  // GT chair predicted as person
  EXPECT_EQ(r.confusion[1][2], 0);  // ... so it is not also counted as a plain miss
  EXPECT_EQ(r.confusion[0][0], 2);
  EXPECT_NEAR(r.overall.precision, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(r.overall.recall, 2.0 / 3.0, 1e-12);
  // Score threshold drops the 0.7 detection.
  DetectionEvalOptions opt;
  opt.score_threshold = 0.75;
  DetectionEvalResult r2 = EvaluateDetections(gt, dets, opt);
  EXPECT_EQ(r2.overall.num_dets, 2);
  EXPECT_EQ(r2.confusion[1][2], 1);
}

TEST(DetectionEval, RejectsDetectionsOnUnknownImages) {
  CocoDataset gt = MakeGt({Gt(1, 1, 1, {0, 0, 10, 10})});
  EXPECT_THROW(EvaluateDetections(gt, {Det(7, 1, {0, 0, 10, 10}, 0.5)}), InputError);
  DetectionEvalOptions opt;
  opt.ground_truth_name = "gt.json";
  opt.detections_name = "dets.json";
  try {
    EvaluateDetections(gt, {Det(1, 1, {0, 0, 10, 10}, 0.5), Det(7, 1, {0, 0, 10, 10}, 0.5)}, opt);
    ADD_FAILURE() << "a detection on an unknown image was accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("dets.json: [1]: image_id 7", 0), 0u) << m;
    EXPECT_NE(m.find("gt.json"), std::string::npos) << m;
  }
}

TEST(DetectionCoco, MalformedFilesNameTheProblem) {
  auto expect_error = [](const std::string& text, const std::string& needle, bool results) {
    try {
      if (results)
        ParseCocoResults(text, "x.json");
      else
        ParseCocoDataset(text, "x.json");
      ADD_FAILURE() << "no error for " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("x.json"), std::string::npos);
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error("{not json", "not valid JSON", false);
  expect_error("[]", "JSON object", false);
  const std::string cats = R"("categories":[{"id":1,"name":"person"}])";
  expect_error(R"({"images":[{"id":1}],"annotations":[{"id":1,"image_id":2,"category_id":1,"bbox":[0,0,1,1]}],)" + cats + "}",
               "image_id 2", false);
  expect_error(R"({"images":[{"id":1}],"annotations":[{"id":1,"image_id":1,"category_id":1,"bbox":[0,0,1]}],)" + cats + "}",
               "annotations[0].bbox", false);
  // Ground truth: all three lists are required, sizes are not negative, categories are known.
  expect_error(R"({"images":[{"id":1}],)" + cats + "}", "\"annotations\"", false);
  expect_error(R"({"images":[{"id":1}],"annotations":[]})", "\"categories\"", false);
  expect_error(R"({"images":[{"id":1,"width":-5,"height":4}],"annotations":[],)" + cats + "}", "images[0].width", false);
  expect_error(R"({"images":[{"id":1,"width":5,"height":3000000000}],"annotations":[],)" + cats + "}",
               "images[0].height", false);
  expect_error(R"({"images":[{"id":1}],"annotations":[{"id":1,"image_id":1,"category_id":3,"bbox":[0,0,1,1]}],)" + cats +
                   "}",
               "category_id 3", false);
  expect_error(R"({"images":[{"id":18446744073709551615}],"annotations":[],)" + cats + "}", "images[0].id", false);
  // Numbers beyond double's range are a JSON error naming the file (nlohmann throws out_of_range, not parse_error).
  expect_error(R"({"images":[{"id":1,"width":1e309}],"annotations":[],)" + cats + "}", "1e309", false);
  expect_error(R"([{"image_id":1,"category_id":1,"bbox":[1e309,0,1,1],"score":1}])", "1e309", true);
  expect_error(R"([{"image_id":1,"category_id":99999999999,"bbox":[0,0,1,1],"score":1}])", "[0].category_id", true);
  expect_error(R"({"images":[{"id":1},{"id":1}]})", "duplicate image id", false);
  expect_error(R"([{"image_id":1,"category_id":1,"bbox":[0,0,1,1]}])", "score", true);
  expect_error(R"([{"image_id":"a","category_id":1,"bbox":[0,0,1,1],"score":1}])", "image_id", true);
  expect_error(R"({"a":1})", "results", true);
}

TEST(DetectionCoco, DatasetJsonRoundTrip) {
  const auto dir = SharedData("detection/coco_val2017_indoor");
  CocoDataset a = ReadCocoDataset(dir / "instances.json");
  CocoDataset b = ParseCocoDataset(CocoDatasetToJson(a), "round trip");
  ASSERT_EQ(a.annotations.size(), b.annotations.size());
  ASSERT_EQ(a.images.size(), b.images.size());
  EXPECT_EQ(a.categories.size(), 80u);
  for (size_t i = 0; i < a.annotations.size(); ++i) {
    EXPECT_EQ(a.annotations[i].bbox, b.annotations[i].bbox);
    EXPECT_EQ(a.annotations[i].area, b.annotations[i].area);
    EXPECT_EQ(a.annotations[i].segmentation_json, b.annotations[i].segmentation_json);
  }
  for (const auto& c : a.categories) {
    bool found = false;
    for (const auto& k : Coco80Categories()) found |= (k.id == c.id && k.name == c.name);
    EXPECT_TRUE(found) << c.name;
  }
}

}  // namespace
}  // namespace vitrine::eval
