#include "vitrine/stereo/delaunay.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numeric>
#include <limits>
#include <utility>

#include <fmt/format.h>

#include "vitrine/core/error.h"

namespace vitrine::stereo {
namespace {

// Sweep-hull incremental Delaunay triangulation (after Delaunator, V. Agafonkin) with
// exact predicates on integer coordinates:
//  - points are inserted in order of exact (integer) distance from a centre, so every new
//    point lies strictly outside the hull of the points before it and always sees a hull
//    edge; triangles are added for the visible edges and made Delaunay by edge flips;
//  - orientation uses int64 and the in-circle test __int128, both exact for coordinate
//    differences below 2^26, so no degenerate (co-circular, collinear) configuration can
//    make the algorithm loop or lose a point. Co-circular points are not flipped, which
//    picks one of the valid triangulations deterministically.
constexpr int64_t kMaxCoord = int64_t(1) << 25;

struct IPoint {
  int64_t x, y;
};

inline int64_t Orient(const IPoint& a, const IPoint& b, const IPoint& c) {
  return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

// > 0 when d lies strictly inside the circumcircle of the positively oriented (a, b, c).
// I = int64_t is exact for coordinate differences below 2^12 (|det| < 2^52), __int128
// for differences below 2^26.
template <class I>
inline bool InCircle(const IPoint& a, const IPoint& b, const IPoint& c, const IPoint& d) {
  const I dx = a.x - d.x, dy = a.y - d.y, ex = b.x - d.x, ey = b.y - d.y, fx = c.x - d.x, fy = c.y - d.y;
  const I ap = dx * dx + dy * dy, bp = ex * ex + ey * ey, cp = fx * fx + fy * fy;
  return dx * (ey * cp - bp * fy) - dy * (ex * cp - bp * fx) + ap * (ex * fy - ey * fx) > 0;
}

template <class Wide>
class SweepHull {
 public:
  // dist_max_bits: bound on the bit width of squared distances between the points.
  SweepHull(std::vector<IPoint> pts, int dist_max_bits) : p_(std::move(pts)), dist_max_bits_(dist_max_bits) {}

  // Triangles as vertex triples into the points (positively oriented); empty when all
  // points are collinear. Points must be distinct.
  std::vector<int> Run() {
    const int n = static_cast<int>(p_.size());
    if (n < 3) return {};
    int64_t x0 = p_[0].x, x1 = x0, y0 = p_[0].y, y1 = y0;
    for (const auto& q : p_) x0 = std::min(x0, q.x), x1 = std::max(x1, q.x), y0 = std::min(y0, q.y), y1 = std::max(y1, q.y);
    c_ = {(x0 + x1) / 2, (y0 + y1) / 2};
    std::vector<int64_t> dist(n);
    for (int i = 0; i < n; ++i) {
      const int64_t dx = p_[i].x - c_.x, dy = p_[i].y - c_.y;
      dist[i] = dx * dx + dy * dy;
    }
    std::vector<int> ids(n);
    if (dist_max_bits_ + 28 <= 64) {
      // One integer key per point (distance, index): much faster to sort than a comparator.
      std::vector<uint64_t> key(n);
      for (int i = 0; i < n; ++i) key[i] = (static_cast<uint64_t>(dist[i]) << 28) | static_cast<uint64_t>(i);
      std::sort(key.begin(), key.end());
      for (int i = 0; i < n; ++i) ids[i] = static_cast<int>(key[i] & ((uint64_t(1) << 28) - 1));
    } else {
      std::iota(ids.begin(), ids.end(), 0);
      std::sort(ids.begin(), ids.end(), [&](int a, int b) { return dist[a] != dist[b] ? dist[a] < dist[b] : a < b; });
    }
    // Seed: the two nearest points and the nearest one off their line.
    const int i0 = ids[0];
    int i1 = ids[1];
    int k2 = 2;
    while (k2 < n && Orient(p_[i0], p_[i1], p_[ids[k2]]) == 0) ++k2;
    if (k2 == n) return {};  // all collinear
    int i2 = ids[k2];
    if (Orient(p_[i0], p_[i1], p_[i2]) < 0) std::swap(i1, i2);

    triangles_.reserve(static_cast<size_t>(n) * 6);
    halfedges_.reserve(static_cast<size_t>(n) * 6);
    next_.assign(n, -1), prev_.assign(n, -1), tri_.assign(n, -1);
    hash_size_ = std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n)))));
    hash_.assign(hash_size_, -1);
    hull_start_ = i0;
    next_[i0] = prev_[i2] = i1;
    next_[i1] = prev_[i0] = i2;
    next_[i2] = prev_[i1] = i0;
    tri_[i0] = 0, tri_[i1] = 1, tri_[i2] = 2;
    hash_[HashKey(p_[i0])] = i0;
    hash_[HashKey(p_[i1])] = i1;
    hash_[HashKey(p_[i2])] = i2;
    AddTriangle(i0, i1, i2, -1, -1, -1);

    for (int k = 0; k < n; ++k) {
      const int i = ids[k];
      if (i == i0 || i == i1 || i == i2) continue;
      const IPoint& pi = p_[i];
      // A hull vertex near the point's angle to start from (any start is correct).
      int start = 0;
      for (int j = 0, key = HashKey(pi); j < hash_size_; ++j) {
        start = hash_[(key + j) % hash_size_];
        if (start != -1 && start != next_[start]) break;
      }
      start = prev_[start];
      // First visible edge (e, next[e]): the point is on its outer side.
      int e = start;
      while (Orient(pi, p_[e], p_[next_[e]]) >= 0) {
        e = next_[e];
        if (e == start) throw Error("Delaunay triangulation: point inside the hull (internal error)");
      }
      int t = AddTriangle(e, i, next_[e], -1, -1, tri_[e]);
      tri_[i] = Legalize(t + 2);
      tri_[e] = t;
      // Walk forward through the visible edges.
      int nn = next_[e];
      for (int q = next_[nn]; Orient(pi, p_[nn], p_[q]) < 0; q = next_[nn]) {
        t = AddTriangle(nn, i, q, tri_[i], -1, tri_[nn]);
        tri_[i] = Legalize(t + 2);
        next_[nn] = nn;  // removed from the hull
        nn = q;
      }
      // And backward, when the first edge tried was already visible.
      if (e == start) {
        for (int q = prev_[e]; Orient(pi, p_[q], p_[e]) < 0; q = prev_[e]) {
          t = AddTriangle(q, i, e, -1, tri_[e], tri_[q]);
          Legalize(t + 2);
          tri_[q] = t;
          next_[e] = e;
          e = q;
        }
      }
      hull_start_ = prev_[i] = e;
      next_[e] = prev_[nn] = i;
      next_[i] = nn;
      hash_[HashKey(pi)] = i;
      hash_[HashKey(p_[e])] = e;
    }
    return std::move(triangles_);
  }

 private:
  int HashKey(const IPoint& q) const {
    // Pseudo-angle of q around the centre in [0, 1].
    const double dx = static_cast<double>(q.x - c_.x), dy = static_cast<double>(q.y - c_.y);
    const double s = std::abs(dx) + std::abs(dy);
    const double r = s > 0 ? dx / s : 0;
    const double angle = (dy > 0 ? 3 - r : 1 + r) / 4;
    return static_cast<int>(std::floor(angle * hash_size_)) % hash_size_;
  }

  void Link(int a, int b) {
    halfedges_[a] = b;
    if (b != -1) halfedges_[b] = a;
  }

  int AddTriangle(int i0, int i1, int i2, int a, int b, int c) {
    const int t = static_cast<int>(triangles_.size());
    triangles_.push_back(i0), triangles_.push_back(i1), triangles_.push_back(i2);
    halfedges_.push_back(-1), halfedges_.push_back(-1), halfedges_.push_back(-1);
    Link(t, a), Link(t + 1, b), Link(t + 2, c);
    return t;
  }

  // Flips edge a and, recursively, the edges it exposes until all are locally Delaunay.
  // Returns the halfedge that replaces a's predecessor (Delaunator's convention).
  int Legalize(int a) {
    int ar = 0;
    stack_.clear();
    for (;;) {
      const int b = halfedges_[a];
      const int a0 = a - a % 3;
      ar = a0 + (a + 2) % 3;
      if (b == -1) {  // hull edge
        if (stack_.empty()) break;
        a = stack_.back();
        stack_.pop_back();
        continue;
      }
      const int b0 = b - b % 3;
      const int al = a0 + (a + 1) % 3;
      const int bl = b0 + (b + 2) % 3;
      const int p0 = triangles_[ar], pr = triangles_[a], pl = triangles_[al], p1 = triangles_[bl];
      if (InCircle<Wide>(p_[p0], p_[pr], p_[pl], p_[p1])) {
        triangles_[a] = p1;
        triangles_[b] = p0;
        const int hbl = halfedges_[bl];
        if (hbl == -1 && tri_[p1] == bl) {
          // The flipped edge's neighbour is the hull edge leaving p1: fix its reference.
          tri_[p1] = a;
        } else if (hbl == -1) {  // (Delaunator's general search; not normally reached)
          int e = hull_start_;
          do {
            if (tri_[e] == bl) {
              tri_[e] = a;
              break;
            }
            e = prev_[e];
          } while (e != hull_start_);
        }
        Link(a, hbl);
        Link(b, halfedges_[ar]);
        Link(ar, bl);
        stack_.push_back(b0 + (b + 1) % 3);
      } else {
        if (stack_.empty()) break;
        a = stack_.back();
        stack_.pop_back();
      }
    }
    return ar;
  }

  std::vector<IPoint> p_;
  IPoint c_{0, 0};
  std::vector<int> triangles_, halfedges_;
  std::vector<int> next_, prev_, tri_, hash_, stack_;
  int dist_max_bits_ = 64;
  int hash_size_ = 1;
  int hull_start_ = 0;
};

}  // namespace

std::vector<Triangle> DelaunayTriangulate(const std::vector<cv::Point2f>& points) {
  std::vector<Triangle> triangles;
  for (const auto& p : points)
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) throw Error("Delaunay triangulation: non-finite point");
  if (points.size() < 3) return triangles;
  if (points.size() > (size_t(1) << 28)) throw Error(fmt::format("Delaunay triangulation: too many points ({})", points.size()));
  // Integer coordinates: the input itself when it is integral and small (support points),
  // else the bounding box scaled by a power of two (exact for floats up to 2^25 wide)
  // to [0, 2^25]; points that land on the same integer point are merged.
  float fx0 = points[0].x, fx1 = fx0, fy0 = points[0].y, fy1 = fy0;
  bool integral = true;
  for (const auto& p : points) {
    fx0 = std::min(fx0, p.x), fx1 = std::max(fx1, p.x), fy0 = std::min(fy0, p.y), fy1 = std::max(fy1, p.y);
    integral = integral && p.x == std::floor(p.x) && p.y == std::floor(p.y);
  }
  const double span = std::max(double(fx1) - fx0, double(fy1) - fy0);
  integral = integral && std::abs(fx0) < kMaxCoord && std::abs(fx1) < kMaxCoord && std::abs(fy0) < kMaxCoord &&
             std::abs(fy1) < kMaxCoord;
  double scale = 1;
  if (!integral && span > 0) scale = std::exp2(std::floor(std::log2(double(kMaxCoord) / span)));
  std::vector<IPoint> all(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    if (integral) all[i] = {static_cast<int64_t>(points[i].x), static_cast<int64_t>(points[i].y)};
    else all[i] = {std::llround((double(points[i].x) - fx0) * scale), std::llround((double(points[i].y) - fy0) * scale)};
  }
  // Duplicates (after rounding): the first occurrence is kept.
  std::vector<int> by_pos(points.size());
  bool from_bitmap = false;
  {
    // Image-sized inputs: a bit map; else sorted by (x, y, index).
    int64_t mx = std::numeric_limits<int64_t>::max(), my = mx, Mx = std::numeric_limits<int64_t>::min(), My = Mx;
    for (const auto& q : all) mx = std::min(mx, q.x), my = std::min(my, q.y), Mx = std::max(Mx, q.x), My = std::max(My, q.y);
    if (Mx - mx < 4096 && My - my < 4096) {
      // Image-sized: a bit map of occupied positions (first occurrence wins), no sort.
      const size_t bw = static_cast<size_t>(Mx - mx + 1);
      std::vector<uint64_t> bits((bw * static_cast<size_t>(My - my + 1) + 63) / 64, 0);
      by_pos.clear();
      for (size_t i = 0; i < points.size(); ++i) {
        const size_t b = static_cast<size_t>(all[i].y - my) * bw + static_cast<size_t>(all[i].x - mx);
        const uint64_t m = uint64_t(1) << (b % 64);
        if (!(bits[b / 64] & m)) bits[b / 64] |= m, by_pos.push_back(static_cast<int>(i));
      }
      from_bitmap = true;
    } else {
      std::iota(by_pos.begin(), by_pos.end(), 0);
      std::sort(by_pos.begin(), by_pos.end(), [&](int a, int b) {
        return all[a].x != all[b].x ? all[a].x < all[b].x : all[a].y != all[b].y ? all[a].y < all[b].y : a < b;
      });
    }
  }
  std::vector<uint8_t> keep(points.size(), 0);
  if (from_bitmap) {  // the kept indices
    for (int i : by_pos) keep[i] = 1;
  } else {
    for (size_t k = 0; k < by_pos.size(); ++k)
      keep[by_pos[k]] = k == 0 || all[by_pos[k]].x != all[by_pos[k - 1]].x || all[by_pos[k]].y != all[by_pos[k - 1]].y;
  }
  std::vector<IPoint> ip;
  std::vector<int> order;  // input index of each distinct point
  ip.reserve(points.size()), order.reserve(points.size());
  int64_t ix0 = std::numeric_limits<int64_t>::max(), ix1 = std::numeric_limits<int64_t>::min(), iy0 = ix0, iy1 = ix1;
  for (int i = 0; i < static_cast<int>(points.size()); ++i) {
    if (!keep[i]) continue;
    ip.push_back(all[i]);
    order.push_back(i);
    ix0 = std::min(ix0, all[i].x), ix1 = std::max(ix1, all[i].x), iy0 = std::min(iy0, all[i].y), iy1 = std::max(iy1, all[i].y);
  }
  if (ip.size() < 3) return triangles;
  const bool small = ix1 - ix0 < 4096 && iy1 - iy0 < 4096;  // image-sized support sets
  const std::vector<int> t = small ? SweepHull<int64_t>(std::move(ip), 25).Run() : SweepHull<__int128>(std::move(ip), 64).Run();
  triangles.reserve(t.size() / 3);
  for (size_t k = 0; k + 2 < t.size(); k += 3) {
    Triangle tri{order[t[k]], order[t[k + 1]], order[t[k + 2]]};
    const cv::Point2f a = points[tri[0]], b = points[tri[1]], c = points[tri[2]];
    const double cross = double(b.x - a.x) * (c.y - a.y) - double(b.y - a.y) * (c.x - a.x);
    if (cross == 0) continue;  // degenerate sliver (only possible after rounding)
    if (cross < 0) std::swap(tri[1], tri[2]);
    triangles.push_back(tri);
  }
  // Canonical order: smallest index first, triangles sorted lexicographically (bucketed by
  // the first index, which is O(n); a bucket holds the few triangles around one vertex).
  for (auto& tr : triangles) std::rotate(tr.begin(), std::min_element(tr.begin(), tr.end()), tr.end());
  std::vector<int> start(points.size() + 1, 0);
  for (const auto& tr : triangles) ++start[tr[0] + 1];
  for (size_t i = 0; i < points.size(); ++i) start[i + 1] += start[i];
  std::vector<Triangle> sorted(triangles.size());
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (const auto& tr : triangles) sorted[fill[tr[0]]++] = tr;
  }
  for (size_t i = 0; i < points.size(); ++i)
    if (start[i + 1] - start[i] > 1) std::sort(sorted.begin() + start[i], sorted.begin() + start[i + 1]);
  triangles = std::move(sorted);
  return triangles;
}

}  // namespace vitrine::stereo
