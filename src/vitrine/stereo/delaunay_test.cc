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

// Hull vertices including points on hull edges (the triangulation keeps them as vertices).
int HullPointCount(const std::vector<cv::Point2f>& p) {
  int h = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    // p[i] is on the hull when some closed half-plane through it holds every point: test
    // the directions towards every other point's perpendiculars (small n only).
    bool on_hull = false;
    for (size_t j = 0; j < p.size() && !on_hull; ++j) {
      if (p[j] == p[i]) continue;
      for (int side : {-1, 1}) {
        bool all = true;
        for (size_t k = 0; k < p.size() && all; ++k) all = side * Cross(p[i], p[j], p[k]) >= 0;
        on_hull = on_hull || all;
      }
    }
    h += on_hull;
  }
  return h;
}

void CheckDelaunay(const std::vector<cv::Point2f>& p, const std::vector<Triangle>& tris) {
  std::set<std::pair<float, float>> distinct;
  for (const auto& q : p) distinct.insert({q.x, q.y});
  const int n = static_cast<int>(distinct.size());
  // Triangle count of a triangulation whose vertices are all the points: 2n - 2 - h.
  std::vector<cv::Point2f> uniq;
  for (const auto& [x, y] : distinct) uniq.emplace_back(x, y);
  EXPECT_EQ(static_cast<int>(tris.size()), 2 * n - 2 - HullPointCount(uniq));
  std::set<int> used;
  for (const auto& t : tris) {
    EXPECT_GT(Cross(p[t[0]], p[t[1]], p[t[2]]), 0);
    for (int k : t) used.insert(k);
    for (const auto& q : uniq) ASSERT_FALSE(InCircle(p[t[0]], p[t[1]], p[t[2]], q)) << "empty circumcircle violated";
  }
  EXPECT_EQ(static_cast<int>(used.size()), n);  // every distinct point is a vertex
}

TEST(Delaunay, RandomSetsSatisfyTheEmptyCircleAndCountProperties) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 3 + trial * 7;
    // Small integer ranges give many duplicates, collinear and co-circular points.
    const int range = trial % 2 ? 12 : 1000;
    std::uniform_int_distribution<int> d(0, range);
    std::vector<cv::Point2f> p;
    for (int i = 0; i < n; ++i) p.emplace_back(float(d(rng)), float(d(rng)));
    CheckDelaunay(p, DelaunayTriangulate(p));
  }
}

TEST(Delaunay, NonIntegerCoordinates) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> d(-3.f, 7.f);
  std::vector<cv::Point2f> p;
  for (int i = 0; i < 200; ++i) p.emplace_back(d(rng), d(rng));
  const auto tris = DelaunayTriangulate(p);
  EXPECT_EQ(tris.size(), size_t(2 * 200 - 2 - HullPointCount(p)));
  for (const auto& t : tris) EXPECT_GT(Cross(p[t[0]], p[t[1]], p[t[2]]), 0);
}

TEST(Delaunay, CollinearPointsOnTheHullAreKept) {
  // A 5x5 block plus collinear points along its bottom edge and a far line.
  std::vector<cv::Point2f> p;
  for (int i = 0; i <= 4; ++i)
    for (int j = 0; j <= 4; ++j) p.emplace_back(j * 10.f, i * 10.f);
  for (int j = 0; j <= 8; ++j) p.emplace_back(j * 5.f, 80.f);
  CheckDelaunay(p, DelaunayTriangulate(p));
  EXPECT_TRUE(DelaunayTriangulate({{0, 5}, {3, 5}, {9, 5}, {1, 5}, {3, 5}}).empty());  // one horizontal line
  EXPECT_TRUE(DelaunayTriangulate({{2, 0}, {2, 7}, {2, 3}}).empty());                  // vertical
}

TEST(Delaunay, SupportGridSizedInput) {
  // ~10k points of a 5-px grid with gaps, as the support matcher produces.
  std::mt19937 rng(3);
  std::vector<cv::Point2f> p;
  for (int v = 2; v < 375; v += 5)
    for (int u = 2; u < 1242; u += 5)
      if (rng() % 10 < 6) p.emplace_back(float(u), float(v));
  const auto tris = DelaunayTriangulate(p);
  double area = 0;
  for (const auto& t : tris) area += Cross(p[t[0]], p[t[1]], p[t[2]]) / 2;
  EXPECT_NEAR(area, HullArea(p), 1e-6 * HullArea(p));
  // Spot-check the empty-circle property on a sample of triangles.
  for (size_t k = 0; k < tris.size(); k += 97)
    for (const auto& q : p) ASSERT_FALSE(InCircle(p[tris[k][0]], p[tris[k][1]], p[tris[k][2]], q));
}

TEST(Delaunay, NonFiniteInputIsAnError) {
  EXPECT_THROW(DelaunayTriangulate({{0, 0}, {1, 0}, {0, std::numeric_limits<float>::quiet_NaN()}}), std::exception);
}

}  // namespace
}  // namespace vitrine::stereo
