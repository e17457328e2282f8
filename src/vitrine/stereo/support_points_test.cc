#include "vitrine/stereo/support_points.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"
#include "vitrine/stereo/s_elas_testing.h"

namespace vitrine::stereo {
namespace {

SupportOptions Opts(int dmax) {
  SupportOptions o;
  o.disp_max = dmax;
  return o;
}

TEST(SupportPoints, FrontoParallelPlaneGivesExactDisparities) {
  const auto pair = testing::MakePair({120, 60}, [](int, int) { return 7.f; });
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  const SupportGrid grid = MatchSupportGrid(dl, dr, Opts(20));
  const auto points = grid.ToPoints();
  ASSERT_GT(points.size(), 100u);
  for (const auto& p : points) {
    if (p.u >= 7 + 4) EXPECT_EQ(p.d, 7.f) << p.u << "," << p.v;  // left of that the synthetic left image is reflected
  }
}

TEST(SupportPoints, SameResultForAnyThreadCount) {
  const auto pair = testing::MakePair({160, 80}, [](int u, int) { return 3.f + u * 0.05f; });
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  const SupportGrid a = MatchSupportGrid(dl, dr, Opts(20), 1);
  const SupportGrid b = MatchSupportGrid(dl, dr, Opts(20), 3);
  EXPECT_EQ(cv::norm(a.disp, b.disp, cv::NORM_INF), 0.0);
}

TEST(SupportPoints, LeftRightCheckRejectsOccludedPoints) {
  // Foreground square at d = 16 over a background at d = 4: left background pixels
  // u in [68, 80) map to right u - 4, where the right image shows the foreground.
  const auto pair = testing::MakeLayeredPair({160, 80}, cv::Rect(80, 20, 40, 40), 4, 16);
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  SupportOptions o = Opts(24);
  o.step = 1;
  const SupportGrid grid = MatchSupportGrid(dl, dr, o);
  int occluded_accepted = 0, visible_accepted = 0, wrong = 0, total = 0;
  for (const auto& p : grid.ToPoints()) {
    ++total;
    // Interior of the occluded band (the 9x9 matching window reaches 2 px into each side).
    if (p.v >= 22 && p.v < 58 && p.u >= 70 && p.u < 78) ++occluded_accepted;
    if (p.v >= 22 && p.v < 58 && p.u >= 30 && p.u < 38) ++visible_accepted;  // same-size visible band
    if (std::abs(p.d - pair.gt(p.v, p.u)) > 1) ++wrong;
  }
  const int band = 36 * 8;
  EXPECT_GT(visible_accepted, band * 8 / 10);
  EXPECT_LT(occluded_accepted, band / 20);
  EXPECT_LT(wrong, total / 50);
}

TEST(SupportPoints, UntexturedCandidatesAreSkipped) {
  cv::Mat flat(60, 100, CV_8UC1, cv::Scalar(50));
  const auto d = ComputeDescriptors(flat);
  EXPECT_EQ(MatchSupportGrid(d, d, Opts(20)).Count(), 0);
}

TEST(SupportPoints, InconsistentSupportIsRemoved) {
  SupportGrid g;
  g.disp = cv::Mat1f(9, 9, 10.f);
  g.disp(4, 4) = 40;  // outlier
  SupportOptions o;
  o.incon_window = 2, o.incon_threshold = 5, o.incon_min_support = 3;
  EXPECT_EQ(RemoveInconsistentSupports(g, o), 1);
  EXPECT_LT(g.disp(4, 4), 0);
  EXPECT_EQ(g.disp(4, 5), 10.f);
}

TEST(SupportPoints, RedundantInteriorOfConstantRunIsRemoved) {
  SupportGrid g;
  g.disp = cv::Mat1f(1, 6, 10.f);
  g.disp(0, 5) = 30;
  SupportOptions o;
  o.redun_max_dist = 2, o.redun_threshold = 1;
  EXPECT_EQ(RemoveRedundantSupports(g, o), 2);
  // 1 and 2 go (kept predecessor 0 within 2 cells, similar successor); 3 stays because
  // its kept predecessor is 3 cells away; 4 stays because its successor differs.
  EXPECT_EQ(g.disp(0, 0), 10.f);
  EXPECT_LT(g.disp(0, 1), 0);
  EXPECT_LT(g.disp(0, 2), 0);
  EXPECT_EQ(g.disp(0, 3), 10.f);
  EXPECT_EQ(g.disp(0, 4), 10.f);
  EXPECT_EQ(g.disp(0, 5), 30.f);
}

TEST(SupportPoints, RedundancyRemovalDoesNotDriftOnRamps) {
  // A bump of slope 1 per cell: neighbours always agree within 1, but removing all
  // interior points would flatten the bump. The greedy rule keeps it within 1 px.
  SupportGrid g;
  const float bump[] = {10, 11, 12, 13, 14, 13, 12, 11, 10};
  g.disp = cv::Mat1f(1, 9);
  for (int j = 0; j < 9; ++j) g.disp(0, j) = bump[j];
  SupportOptions o;
  o.redun_max_dist = 5, o.redun_threshold = 1;
  RemoveRedundantSupports(g, o);
  // Linear interpolation between kept supports stays within the threshold everywhere.
  int prev = -1;
  for (int j = 0; j < 9; ++j) {
    if (g.disp(0, j) < 0) continue;
    if (prev >= 0)
      for (int k = prev + 1; k < j; ++k) {
        const float interp = g.disp(0, prev) + (g.disp(0, j) - g.disp(0, prev)) * (k - prev) / float(j - prev);
        EXPECT_LE(std::abs(interp - bump[k]), 1.0f) << k;
      }
    prev = j;
  }
  EXPECT_GE(g.disp(0, 4), 0);  // the peak survives
}

TEST(SupportPoints, CornersTakeTheNearestDisparity) {
  std::vector<SupportPoint> p{{10, 10, 5}, {90, 50, 9}};
  AddCornerSupports(p, 100, 60);
  ASSERT_EQ(p.size(), 6u);
  EXPECT_EQ(p[2].u, 0);
  EXPECT_EQ(p[2].d, 5.f);
  EXPECT_EQ(p[5].u, 99);
  EXPECT_EQ(p[5].v, 59);
  EXPECT_EQ(p[5].d, 9.f);
}

TEST(SupportPoints, RightViewShiftsByDisparity) {
  const auto r = ToRightView({{10, 3, 4}, {2, 3, 5}}, 50);
  ASSERT_EQ(r.size(), 1u);  // the second falls outside the right image
  EXPECT_EQ(r[0].u, 6);
}

TEST(SupportPoints, RejectsBadOptions) {
  SupportOptions o;
  o.uniqueness = 1.5;
  EXPECT_THROW(o.Check(), OptionsError);
}

}  // namespace
}  // namespace vitrine::stereo
