#include "vitrine/eval/detection_sweep.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"
#include "vitrine/eval/detection_eval.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::eval {
namespace {

using vitrine::testing::SharedData;

const std::vector<int> kNine = {1, 62, 63, 67, 72, 73, 74, 76, 82};

CocoAnnotation Box(int64_t image, int cat, double x, double score = 1, bool crowd = false) {
  CocoAnnotation a;
  a.image_id = image;
  a.category_id = cat;
  a.bbox = {x, 10, 50, 50};
  a.area = 2500;
  a.score = score;
  a.iscrowd = crowd;
  return a;
}

CocoDataset TwoClassGt(int images) {
  CocoDataset ds;
  for (int i = 1; i <= images; ++i) ds.images.push_back({i, "im" + std::to_string(i) + ".jpg", 640, 480});
  ds.categories = {{1, "person", "person"}, {62, "chair", "furniture"}};
  for (int i = 1; i <= images; ++i) {
    ds.annotations.push_back(Box(i, 1, 0));
    ds.annotations.push_back(Box(i, 62, 200));
  }
  return ds;
}

TEST(DetectionSweep, CountsEqualTheEvaluatorAtEveryThreshold) {
  const auto dir = SharedData("detection/coco_val2017_indoor");
  const CocoDataset gt = ReadCocoDataset(dir / "instances.json");
  const auto dets = ReadCocoResults(dir / "reference" / "shared_yolo-fastest-1.1-xl_thresh0_dets.json");
  const MatchTable table = MatchDetections(gt, dets, kNine);
  std::vector<float> grid{0.05f, 0.2f, 0.25f, 0.4f, 0.7f};
  const auto rows = SweepThresholds(table, grid);
  for (size_t i = 0; i < grid.size(); ++i) {
    DetectionEvalOptions o;
    o.category_ids = kNine;
    o.score_threshold = grid[i];
    const DetectionEvalResult r = EvaluateDetections(gt, dets, o);
    EXPECT_EQ(rows[i].overall.tp, r.overall.tp) << grid[i];
    EXPECT_EQ(rows[i].overall.fp, r.overall.fp) << grid[i];
    EXPECT_EQ(rows[i].overall.fn, r.overall.fn) << grid[i];
    EXPECT_NEAR(rows[i].overall.f1(), r.overall.f1, 1e-12);
    for (size_t k = 0; k < kNine.size(); ++k) EXPECT_EQ(rows[i].per_class[k].tp, r.per_class[k].counts.tp);
  }
  // F1 @ 0.25 of the XL model on this set (models/yolo-fastest-1.1-xl/meta.json): 0.542.
  EXPECT_NEAR(rows[2].overall.f1(), 0.542, 0.005);
}

TEST(DetectionSweep, PerClassThresholdsWhereTheClassesNeedThem) {
  // person: true boxes score 0.9, false ones 0.5; chair: true 0.3, false 0.1.
  const int n = 20;
  const CocoDataset gt = TwoClassGt(n);
  std::vector<CocoAnnotation> dets;
  for (int i = 1; i <= n; ++i) {
    dets.push_back(Box(i, 1, 0, 0.9));
    dets.push_back(Box(i, 1, 400, 0.5));
    dets.push_back(Box(i, 62, 200, 0.3));
    dets.push_back(Box(i, 62, 500, 0.1));
  }
  const MatchTable t = MatchDetections(gt, dets, {});
  FitOptions global;
  global.per_class = false;
  const auto g = FitThresholds(t, global);
  EXPECT_EQ(g[0], g[1]);
  EXPECT_LT(Total(CountAt(t, g)).f1(), 0.9);
  FitOptions pc;
  pc.min_support = 5;
  const auto thr = FitThresholds(t, pc);
  EXPECT_GT(thr[0], 0.5f);
  EXPECT_LE(thr[0], 0.9f);
  EXPECT_GT(thr[1], 0.1f);
  EXPECT_LE(thr[1], 0.3f);
  EXPECT_DOUBLE_EQ(Total(CountAt(t, thr)).f1(), 1.0);
  // Too little support: the class keeps the global threshold.
  pc.min_support = n + 1;
  EXPECT_EQ(FitThresholds(t, pc), g);
  // Cross-validation scores each image once, on thresholds fitted elsewhere.
  pc.min_support = 5;
  const CrossValidation cv = CrossValidateThresholds(t, pc, 4);
  EXPECT_EQ(cv.pooled.tp + cv.pooled.fn, 2 * n);
  EXPECT_DOUBLE_EQ(cv.pooled.f1(), 1.0);
  EXPECT_EQ(cv.fold_f1.size(), 4u);
  EXPECT_THROW(CrossValidateThresholds(t, pc, 1), OptionsError);
  EXPECT_THROW(CrossValidateThresholds(t, pc, n + 1), OptionsError);
}

TEST(DetectionSweep, ImageSubsetsAndCrowdRegions) {
  CocoDataset gt = TwoClassGt(2);
  gt.annotations.push_back(Box(2, 1, 300, 1, /*crowd=*/true));
  std::vector<CocoAnnotation> dets{Box(1, 1, 0, 0.8), Box(2, 1, 300, 0.8)};
  const MatchTable t = MatchDetections(gt, dets, {1});
  const auto one = CountAt(t, {0.5f}, {1});
  EXPECT_EQ(one[0].tp, 1);
  EXPECT_EQ(one[0].fn, 0);
  const auto two = CountAt(t, {0.5f}, {2});
  EXPECT_EQ(two[0].tp, 0);
  EXPECT_EQ(two[0].fp, 1);  // on a crowd region: counted false, as the evaluator's thresholded figures do
  EXPECT_EQ(two[0].fn, 1);
  EXPECT_THROW(CountAt(t, {0.5f, 0.5f}), OptionsError);
  std::vector<CocoAnnotation> stray{Box(9, 1, 0, 0.8)};
  EXPECT_THROW(MatchDetections(gt, stray, {}), InputError);
}

}  // namespace
}  // namespace vitrine::eval
