#include "vitrine/detect/box_fusion.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"

namespace vitrine::detect {
namespace {

Candidate C(float x, float score, int cls = 0) { return {cv::Rect2f(x, 0, 100, 100), cls, score, 0}; }

TEST(BoxFusion, AgreeingBoxesFuseOneSourceBoxesKeepAFraction) {
  const std::vector<std::vector<Candidate>> sources{{C(0, 0.8f), C(500, 0.6f)}, {C(10, 0.4f), C(1000, 0.9f, 1)}};
  auto fused = FuseBoxes(sources, {});
  ASSERT_EQ(fused.size(), 3u);
  // Sorted by weighted score: (1000, 0.9) first, then the cluster of 0.8 + 0.4, then 500 alone.
  const Candidate* both = nullptr;
  for (const auto& c : fused)
    if (c.batch_index == 2) both = &c;
  ASSERT_NE(both, nullptr);
  EXPECT_NEAR(both->score, (0.8f + 0.4f) / 2, 1e-6);
  EXPECT_NEAR(both->box.x, (0.8 * 0 + 0.4 * 10) / 1.2, 1e-4);  // score-weighted
  for (const auto& c : fused)
    if (c.batch_index == 1) EXPECT_NEAR(c.score, (c.class_index == 1 ? 0.9f : 0.6f) / 2, 1e-6);
}

TEST(BoxFusion, ClassesNeverFuseAndWeightsCount) {
  const std::vector<std::vector<Candidate>> sources{{C(0, 0.8f, 0)}, {C(0, 0.8f, 1)}};
  EXPECT_EQ(FuseBoxes(sources, {}).size(), 2u);
  FusionOptions o;
  o.weights = {3, 1};
  const std::vector<std::vector<Candidate>> agree{{C(0, 0.8f)}, {C(20, 0.4f)}};
  auto f = FuseBoxes(agree, o);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_NEAR(f[0].score, (3 * 0.8f + 0.4f) / 4, 1e-6);
  o.weights = {1};
  EXPECT_THROW(FuseBoxes(agree, o), OptionsError);
  o.weights = {1, -1};
  EXPECT_THROW(FuseBoxes(agree, o), OptionsError);
}

TEST(BoxFusion, ResultsFusePerImage) {
  eval::CocoAnnotation a;
  a.image_id = 1, a.category_id = 62, a.bbox = {0, 0, 50, 50}, a.score = 0.6;
  eval::CocoAnnotation b = a;
  b.image_id = 2;
  const auto fused = FuseResults({{a}, {b}}, {});
  ASSERT_EQ(fused.size(), 2u);  // same box, different images: not fused
  for (const auto& f : fused) {
    EXPECT_EQ(f.category_id, 62);
    EXPECT_NEAR(f.score, 0.3, 1e-6);
  }
}

}  // namespace
}  // namespace vitrine::detect
