#include "vitrine/stereo/elas.h"

#include <gtest/gtest.h>

#include "vitrine/stereo/s_elas_testing.h"

namespace vitrine::stereo {
namespace {

TEST(ElasPrior, PlaneThroughVerticesIsExact) {
  const std::vector<SupportPoint> p{{0, 0, 10}, {40, 0, 14}, {0, 20, 8}};
  const auto planes = ComputePlanes(p, {Triangle{0, 1, 2}});
  ASSERT_EQ(planes.size(), 1u);
  for (const auto& q : p) EXPECT_NEAR(planes[0][0] * q.u + planes[0][1] * q.v + planes[0][2], q.d, 1e-5);
  EXPECT_NEAR(planes[0][0], 0.1, 1e-6);
  EXPECT_NEAR(planes[0][1], -0.1, 1e-6);
}

TEST(ElasPrior, RasterizationCoversTrianglesExactly) {
  const std::vector<SupportPoint> p{{0, 0, 0}, {9, 0, 0}, {0, 9, 0}, {9, 9, 0}};
  const cv::Mat1i id = RasterizeTriangles(p, {Triangle{0, 1, 2}, Triangle{1, 3, 2}}, {12, 12});
  for (int v = 0; v < 12; ++v)
    for (int u = 0; u < 12; ++u) {
      if (u > 9 || v > 9) EXPECT_EQ(id(v, u), -1);
      else if (u + v < 9) EXPECT_EQ(id(v, u), 0);
      else if (u + v > 9) EXPECT_EQ(id(v, u), 1);
      else EXPECT_GE(id(v, u), 0);  // the shared edge
    }
}

TEST(ElasPrior, CandidateGridHoldsNeighbourDisparities) {
  const std::vector<SupportPoint> p{{5, 5, 10}, {45, 5, 30}};
  const CandidateGrid g = BuildCandidateGrid(p, {60, 20}, 10, 1, 0, 63);
  EXPECT_EQ(g.cols, 6);
  EXPECT_EQ(g.At(15, 5), (std::vector<int16_t>{9, 10, 11}));  // neighbour cell of the first
  EXPECT_TRUE(g.At(25, 5).empty());
  EXPECT_EQ(g.At(55, 15), (std::vector<int16_t>{29, 30, 31}));
  const CandidateGrid full = FullRangeCandidateGrid({60, 20}, 10, 2, 5);
  EXPECT_EQ(full.At(0, 0), (std::vector<int16_t>{2, 3, 4, 5}));
}

// Dense matching with the exact plane prior recovers the plane.
void CheckDensePlane(const std::function<float(int, int)>& plane, bool subpixel, double max_abs_err, double max_bad) {
  const cv::Size size(160, 90);
  const auto pair = testing::MakePair(size, plane, 11);
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  std::vector<SupportPoint> pts{{0, 0, plane(0, 0)}, {159, 0, plane(159, 0)}, {0, 89, plane(0, 89)}, {159, 89, plane(159, 89)}};
  const std::vector<Triangle> tris{{0, 1, 2}, {1, 3, 2}};
  const PlanePrior prior = BuildPlanePrior(pts, tris, size);
  const CandidateGrid grid = BuildCandidateGrid(pts, size, 20, 1, 0, 40);
  DenseMatchOptions o;
  o.disp_max = 40;
  o.subpixel = subpixel;
  const cv::Mat1f d = DenseMatch(dl, dr, true, prior, grid, o, 2);
  const cv::Rect roi(45, 4, 110, 82);
  EXPECT_LE(testing::BadPercent(d, pair.gt, max_abs_err, roi), max_bad);
}

TEST(ElasDense, FrontoParallelPlaneIsExact) {
  CheckDensePlane([](int, int) { return 12.f; }, false, 0.0, 0.0);
  CheckDensePlane([](int, int) { return 12.f; }, true, 0.5, 0.0);
}

TEST(ElasDense, SlantedPlaneIsSubpixelAccurate) {
  CheckDensePlane([](int u, int v) { return 8.f + 0.08f * u + 0.03f * v; }, true, 0.5, 1.0);
}

TEST(ElasDense, ThreadCountDoesNotChangeTheResult) {
  const cv::Size size(150, 70);
  const auto pair = testing::MakePair(size, [](int u, int) { return 5.f + 0.05f * u; }, 2);
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  const std::vector<SupportPoint> pts{{0, 0, 5}, {149, 0, 12.45f}, {0, 69, 5}, {149, 69, 12.45f}};
  const PlanePrior prior = BuildPlanePrior(pts, {Triangle{0, 1, 2}, Triangle{1, 3, 2}}, size);
  const CandidateGrid grid = BuildCandidateGrid(pts, size, 20, 1, 0, 30);
  DenseMatchOptions o;
  o.disp_max = 30;
  const cv::Mat1f a = DenseMatch(dl, dr, true, prior, grid, o, 1);
  const cv::Mat1f b = DenseMatch(dl, dr, true, prior, grid, o, 4);
  EXPECT_EQ(0, std::memcmp(a.data, b.data, a.total() * sizeof(float)));
}

// The AVX2 kernel (8 pixels per step) must give exactly the scalar kernel's result, for
// both views, with and without planes, sub-pixel on and off, odd sizes and cell sizes.
TEST(ElasDense, VectorKernelMatchesScalarKernel) {
  const cv::Size size(157, 61);
  const auto pair = testing::MakePair(size, [](int u, int v) { return 6.f + 0.09f * u - 0.04f * v; }, 21);
  const auto dl = ComputeDescriptors(pair.left), dr = ComputeDescriptors(pair.right);
  std::vector<SupportPoint> pts;
  for (int v = 0; v < size.height; v += 9)
    for (int u = (v / 9) % 2 * 5; u < size.width; u += 13) pts.push_back({u, v, 6.f + 0.09f * u - 0.04f * v + float((u * v) % 5) - 2});
  std::vector<Triangle> tris;
  for (size_t i = 0; i + 2 < pts.size(); i += 3) tris.push_back({int(i), int(i + 1), int(i + 2)});  // partial cover
  const PlanePrior prior = BuildPlanePrior(pts, tris, size);
  const SimdLevel original = ActiveSimdLevel();
  for (int cell : {7, 20}) {
    const CandidateGrid grid = BuildCandidateGrid(pts, size, cell, 2, 0, 33);
    for (bool subpixel : {true, false})
      for (bool left : {true, false}) {
        DenseMatchOptions o;
        o.disp_max = 33;
        o.subpixel = subpixel;
        SetSimdLevel(SimdLevel::kScalar);
        const cv::Mat1f a = left ? DenseMatch(dl, dr, true, prior, grid, o) : DenseMatch(dr, dl, false, prior, grid, o);
        SetSimdLevel(original);
        const cv::Mat1f b = left ? DenseMatch(dl, dr, true, prior, grid, o) : DenseMatch(dr, dl, false, prior, grid, o);
        ASSERT_EQ(0, std::memcmp(a.data, b.data, a.total() * sizeof(float))) << cell << " " << subpixel << " " << left;
        EXPECT_GT(testing::Density(a), 50.0);
      }
  }
}

TEST(ElasDense, UntexturedPixelsStayInvalid) {
  cv::Mat flat(40, 60, CV_8UC1, cv::Scalar(9));
  const auto d = ComputeDescriptors(flat);
  const CandidateGrid grid = FullRangeCandidateGrid(flat.size(), 20, 0, 10);
  PlanePrior prior;
  prior.triangle = cv::Mat1i(flat.size(), -1);
  DenseMatchOptions o;
  o.disp_max = 10;
  EXPECT_EQ(testing::Density(DenseMatch(d, d, true, prior, grid, o)), 0.0);
}

}  // namespace
}  // namespace vitrine::stereo
