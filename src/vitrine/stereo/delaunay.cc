#include "vitrine/stereo/delaunay.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <unordered_map>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::stereo {

std::vector<Triangle> DelaunayTriangulate(const std::vector<cv::Point2f>& points) {
  std::vector<Triangle> triangles;
  if (points.size() < 3) return triangles;
  float x0 = points[0].x, x1 = x0, y0 = points[0].y, y1 = y0;
  for (const auto& p : points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) throw Error("Delaunay triangulation: non-finite point");
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  // Exact vertex positions map back to input indices (first occurrence wins).
  auto key = [](float x, float y) {
    uint32_t a, b;
    std::memcpy(&a, &x, 4);
    std::memcpy(&b, &y, 4);
    return (uint64_t(a) << 32) | b;
  };
  std::unordered_map<uint64_t, int> index;
  index.reserve(points.size() * 2);
  std::vector<int> order;
  for (int i = 0; i < static_cast<int>(points.size()); ++i)
    if (index.emplace(key(points[i].x, points[i].y), i).second) order.push_back(i);
  if (order.size() < 3) return triangles;
  try {
    // Generous margin: Subdiv2D's virtual outer triangle must enclose all points.
    // (Subdiv2D's outer vertices lie at a finite distance, so a small frame can steal hull
    // triangles from the real points.)
    const float m = 16.f * (std::max(x1 - x0, y1 - y0) + 10.f);
    cv::Subdiv2D subdiv(cv::Rect(static_cast<int>(std::floor(x0 - m)), static_cast<int>(std::floor(y0 - m)),
                                 static_cast<int>(std::ceil(x1 - x0 + 2 * m)), static_cast<int>(std::ceil(y1 - y0 + 2 * m))));
    for (int i : order) subdiv.insert(points[i]);
    std::vector<cv::Vec6f> list;
    subdiv.getTriangleList(list);
    triangles.reserve(list.size());
    for (const auto& t : list) {
      Triangle tri;
      bool ok = true;
      for (int k = 0; k < 3 && ok; ++k) {
        auto it = index.find(key(t[2 * k], t[2 * k + 1]));
        if (it == index.end()) ok = false;  // touches a virtual outer vertex
        else tri[k] = it->second;
      }
      if (!ok) continue;
      const cv::Point2f a = points[tri[0]], b = points[tri[1]], c = points[tri[2]];
      const double cross = double(b.x - a.x) * (c.y - a.y) - double(b.y - a.y) * (c.x - a.x);
      if (cross == 0) continue;  // degenerate sliver
      if (cross < 0) std::swap(tri[1], tri[2]);
      triangles.push_back(tri);
    }
  } catch (const cv::Exception& e) {
    throw Error(fmt::format("Delaunay triangulation of {} points failed: {}", points.size(), e.what()));
  }
  // Subdiv2D's order depends only on the input, but sort for a canonical result.
  for (auto& t : triangles) std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
  std::sort(triangles.begin(), triangles.end());
  return triangles;
}

}  // namespace vitrine::stereo
