#include "vitrine/stereo/support_points.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::stereo {
namespace {

constexpr int kWindow[5][2] = {{0, 0}, {-2, -2}, {2, -2}, {-2, 2}, {2, 2}};
constexpr int kMargin = 2;  // window reach beyond the centre

// Cost of `ref` (u, v) against `other` for disparities d_min..d_max (direction -1: other
// at u - d, i.e. ref is the left image; +1: other at u + d). Returns the best disparity
// or -1 when unique/valid matching is impossible.
int BestMatch(const DescriptorImage& ref, const DescriptorImage& other, int u, int v, int direction,
              const SupportOptions& o, std::vector<int32_t>& cost, std::vector<int32_t>& tmp) {
  const int w = ref.width();
  int dmax = o.disp_max;
  if (direction < 0) dmax = std::min(dmax, u - kMargin);
  else dmax = std::min(dmax, w - 1 - kMargin - u);
  const int n = dmax - o.disp_min + 1;
  if (n < 3) return -1;
  cost.assign(n, 0);
  tmp.resize(n);
  for (const auto& off : kWindow) {
    const int uu = u + off[0], vv = v + off[1];
    DescriptorSadRun(ref.at(uu, vv), other.at(uu + direction * o.disp_min, vv), direction, n, tmp.data());
    for (int i = 0; i < n; ++i) cost[i] += tmp[i];
  }
  int best = 0;
  for (int i = 1; i < n; ++i)
    if (cost[i] < cost[best]) best = i;
  int32_t second = std::numeric_limits<int32_t>::max();
  for (int i = 0; i < n; ++i)
    if (std::abs(i - best) > 1) second = std::min(second, cost[i]);
  if (second == std::numeric_limits<int32_t>::max()) return -1;
  if (!(cost[best] < o.uniqueness * second)) return -1;
  // A minimum at a range end truncated by the image border may be a cut-off slope.
  if (best == n - 1 && dmax < o.disp_max) return -1;
  return best + o.disp_min;
}

}  // namespace

void SupportOptions::Check() const {
  ProblemList p("support point options");
  p.Require(disp_min >= 0, "disp_min must be >= 0");
  p.Require(disp_max > disp_min, "disp_max must be > disp_min");
  p.Require(disp_max <= 1023, "disp_max must be <= 1023");
  p.Require(step >= 1, "support step must be >= 1");
  p.Require(texture >= 0, "support texture must be >= 0");
  p.Require(uniqueness > 0 && uniqueness <= 1, "support uniqueness must be in (0, 1]");
  p.Require(lr_threshold >= 0, "support lr_threshold must be >= 0");
  p.Require(incon_window >= 1 && incon_threshold >= 0 && incon_min_support >= 0, "inconsistency parameters must be >= 0 (window >= 1)");
  p.Require(redun_max_dist >= 1 && redun_threshold >= 0, "redundancy parameters must be >= 0 (distance >= 1)");
  p.ThrowIfAny();
}

std::vector<SupportPoint> SupportGrid::ToPoints() const {
  std::vector<SupportPoint> points;
  for (int i = 0; i < disp.rows; ++i)
    for (int j = 0; j < disp.cols; ++j)
      if (disp(i, j) >= 0) points.push_back({offset + j * step, offset + i * step, disp(i, j)});
  return points;
}

int SupportGrid::Count() const {
  int n = 0;
  for (int i = 0; i < disp.rows; ++i)
    for (int j = 0; j < disp.cols; ++j) n += disp(i, j) >= 0;
  return n;
}

SupportGrid MatchSupportGrid(const DescriptorImage& left, const DescriptorImage& right, const SupportOptions& o,
                             int threads) {
  o.Check();
  if (left.width() != right.width() || left.height() != right.height())
    throw InputError("support matching", "left and right descriptor images differ in size");
  SupportGrid grid;
  grid.step = o.step;
  grid.offset = kMargin;
  const int w = left.width(), h = left.height();
  const int cols = w - 2 * kMargin > 0 ? (w - 1 - 2 * kMargin) / o.step + 1 : 0;
  const int rows = h - 2 * kMargin > 0 ? (h - 1 - 2 * kMargin) / o.step + 1 : 0;
  grid.disp = cv::Mat1f(std::max(rows, 0), std::max(cols, 0), -1.f);
  if (rows <= 0 || cols <= 0) return grid;
  ParallelFor(rows, threads, [&](int begin, int end) {
    std::vector<int32_t> cost, tmp;
    for (int i = begin; i < end; ++i) {
      const int v = kMargin + i * o.step;
      for (int j = 0; j < cols; ++j) {
        const int u = kMargin + j * o.step;
        if (left.Texture(u, v) < o.texture) continue;
        const int d = BestMatch(left, right, u, v, -1, o, cost, tmp);
        if (d < 0) continue;
        const int ur = u - d;
        if (right.Texture(ur, v) < o.texture) continue;
        const int d2 = BestMatch(right, left, ur, v, +1, o, cost, tmp);
        if (d2 < 0 || std::abs(d2 - d) > o.lr_threshold) continue;
        grid.disp(i, j) = static_cast<float>(d);
      }
    }
  });
  return grid;
}

int RemoveInconsistentSupports(SupportGrid& grid, const SupportOptions& o) {
  const cv::Mat1f src = grid.disp.clone();
  int removed = 0;
  const int r = o.incon_window;
  for (int i = 0; i < src.rows; ++i) {
    for (int j = 0; j < src.cols; ++j) {
      const float d = src(i, j);
      if (d < 0) continue;
      int support = 0;
      for (int ii = std::max(0, i - r); ii <= std::min(src.rows - 1, i + r); ++ii)
        for (int jj = std::max(0, j - r); jj <= std::min(src.cols - 1, j + r); ++jj) {
          const float e = src(ii, jj);
          if ((ii != i || jj != j) && e >= 0 && std::abs(e - d) <= o.incon_threshold) ++support;
        }
      if (support < o.incon_min_support) {
        grid.disp(i, j) = -1;
        ++removed;
      }
    }
  }
  return removed;
}

int RemoveRedundantSupports(SupportGrid& grid, const SupportOptions& o) {
  // Greedy along rows, then columns: a support goes when the nearest kept support before
  // it and the nearest support after it (each within redun_max_dist cells) agree with it
  // within redun_threshold. Comparing with *kept* supports bounds the error of the
  // interpolated prior by the threshold (no drift along slanted runs).
  int removed = 0;
  auto pass = [&](int lines, int length, auto at) {
    for (int i = 0; i < lines; ++i) {
      int prev = -1;  // last kept support on this line
      for (int j = 0; j < length; ++j) {
        float& d = at(i, j);
        if (d < 0) continue;
        int next = -1;
        for (int k = j + 1; k < length && k <= j + o.redun_max_dist; ++k)
          if (at(i, k) >= 0) {
            next = k;
            break;
          }
        const bool redundant = prev >= 0 && j - prev <= o.redun_max_dist && next >= 0 &&
                               std::abs(at(i, prev) - d) <= o.redun_threshold &&
                               std::abs(at(i, next) - d) <= o.redun_threshold;
        if (redundant) {
          d = -1;
          ++removed;
        } else {
          prev = j;
        }
      }
    }
  };
  cv::Mat1f& g = grid.disp;
  pass(g.rows, g.cols, [&](int i, int j) -> float& { return g(i, j); });
  pass(g.cols, g.rows, [&](int i, int j) -> float& { return g(j, i); });
  return removed;
}

void AddCornerSupports(std::vector<SupportPoint>& points, int width, int height) {
  if (points.empty()) return;
  const int corners[4][2] = {{0, 0}, {width - 1, 0}, {0, height - 1}, {width - 1, height - 1}};
  std::vector<SupportPoint> added;
  for (const auto& c : corners) {
    long best = std::numeric_limits<long>::max();
    float d = 0;
    bool exists = false;
    for (const auto& p : points) {
      const long du = p.u - c[0], dv = p.v - c[1];
      if (du == 0 && dv == 0) exists = true;
      if (du * du + dv * dv < best) {
        best = du * du + dv * dv;
        d = p.d;
      }
    }
    if (!exists) added.push_back({c[0], c[1], d});
  }
  points.insert(points.end(), added.begin(), added.end());
}

std::vector<SupportPoint> ToRightView(const std::vector<SupportPoint>& left_points, int width) {
  std::vector<SupportPoint> out;
  out.reserve(left_points.size());
  for (const auto& p : left_points) {
    const int ur = static_cast<int>(std::lround(p.u - p.d));
    if (ur >= 0 && ur < width) out.push_back({ur, p.v, p.d});
  }
  return out;
}

}  // namespace vitrine::stereo
