#include "vitrine/stereo/delaunay.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

namespace vitrine::stereo {
namespace {

double Cross(cv::Point2f a, cv::Point2f b, cv::Point2f c) {
  return double(b.x - a.x) * (c.y - a.y) - double(b.y - a.y) * (c.x - a.x);
}

// True when d lies strictly inside the circumcircle of the ccw triangle abc.
bool InCircle(cv::Point2f a, cv::Point2f b, cv::Point2f c, cv::Point2f d) {
  const double adx = a.x - d.x, ady = a.y - d.y, bdx = b.x - d.x, bdy = b.y - d.y, cdx = c.x - d.x, cdy = c.y - d.y;
  const double det = (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy) - (bdx * bdx + bdy * bdy) * (adx * cdy - cdx * ady) +
                     (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady);
  return det > 1e-6;
}

double HullArea(std::vector<cv::Point2f> p) {
  std::vector<cv::Point2f> hull;
  cv::convexHull(p, hull);
  return cv::contourArea(hull);
}

TEST(Delaunay, RandomPointsAreDelaunayAndCoverTheHull) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> du(0, 400), dv(0, 300);
  std::vector<cv::Point2f> p;
  for (int i = 0; i < 300; ++i) p.emplace_back(float(du(rng)), float(dv(rng)));
  const auto tris = DelaunayTriangulate(p);
  ASSERT_FALSE(tris.empty());
  double area = 0;
  for (const auto& t : tris) {
    const double c = Cross(p[t[0]], p[t[1]], p[t[2]]);
    EXPECT_GT(c, 0);  // counter-clockwise (y down: positive cross product)
    area += c / 2;
    for (size_t k = 0; k < p.size(); ++k) {
      if (int(k) == t[0] || int(k) == t[1] || int(k) == t[2]) continue;
      if (p[k] == p[t[0]] || p[k] == p[t[1]] || p[k] == p[t[2]]) continue;  // duplicates
      ASSERT_FALSE(InCircle(p[t[0]], p[t[1]], p[t[2]], p[k])) << "point " << k << " inside a circumcircle";
    }
  }
  EXPECT_NEAR(area, HullArea(p), 1e-3 * HullArea(p));
}

TEST(Delaunay, RegularGridIsFullyTriangulated) {
  // Degenerate (co-circular) input as produced by the support grid.
  std::vector<cv::Point2f> p;
  for (int i = 0; i < 12; ++i)
    for (int j = 0; j < 20; ++j) p.emplace_back(j * 5.f, i * 5.f);
  const auto tris = DelaunayTriangulate(p);
  EXPECT_EQ(tris.size(), size_t(2 * 11 * 19));
  double area = 0;
  for (const auto& t : tris) area += Cross(p[t[0]], p[t[1]], p[t[2]]) / 2;
  EXPECT_NEAR(area, 95.0 * 55.0, 1e-6);
}

TEST(Delaunay, DegenerateInputGivesNoTrianglesNotAnError) {
  EXPECT_TRUE(DelaunayTriangulate({}).empty());
  EXPECT_TRUE(DelaunayTriangulate({{1, 1}, {2, 2}}).empty());
  EXPECT_TRUE(DelaunayTriangulate({{1, 1}, {1, 1}, {1, 1}, {2, 2}}).empty());
  EXPECT_TRUE(DelaunayTriangulate({{0, 0}, {1, 1}, {2, 2}, {3, 3}}).empty());  // collinear
}

TEST(Delaunay, DuplicatesAreMerged) {
  const auto tris = DelaunayTriangulate({{0, 0}, {10, 0}, {0, 10}, {10, 0}});
  ASSERT_EQ(tris.size(), 1u);
  std::set<int> v(tris[0].begin(), tris[0].end());
  EXPECT_EQ(v, (std::set<int>{0, 1, 2}));
}

TEST(Delaunay, NonFiniteInputIsAnError) {
  EXPECT_THROW(DelaunayTriangulate({{0, 0}, {1, 0}, {0, std::numeric_limits<float>::quiet_NaN()}}), std::exception);
}

}  // namespace
}  // namespace vitrine::stereo
