#include "vitrine/stereo/hole_filling.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::stereo {
namespace {

inline bool Valid(float d) { return std::isfinite(d); }

// Fills one line of `n` values spaced `stride` apart.
int FillLine(float* p, int n, ptrdiff_t stride, const HoleFillOptions& o) {
  int filled = 0;
  int u = 0;
  while (u < n) {
    if (Valid(p[u * stride])) {
      ++u;
      continue;
    }
    const int begin = u;
    while (u < n && !Valid(p[u * stride])) ++u;
    const int end = u;  // run is [begin, end)
    const int len = end - begin;
    if (o.max_run > 0 && len > o.max_run) continue;
    const bool has_l = begin > 0, has_r = end < n;
    float value;
    if (has_l && has_r) {
      const float dl = p[(begin - 1) * stride], dr = p[end * stride];
      value = std::abs(dl - dr) < o.discontinuity_threshold ? 0.5f * (dl + dr) : std::min(dl, dr);
    } else if (o.fill_borders && (has_l || has_r)) {
      value = has_l ? p[(begin - 1) * stride] : p[end * stride];
    } else {
      continue;
    }
    for (int k = begin; k < end; ++k) p[k * stride] = value;
    filled += len;
  }
  return filled;
}

}  // namespace

void HoleFillOptions::Check() const {
  ProblemList p("hole filling options");
  p.Require(discontinuity_threshold >= 0, "discontinuity_threshold must be >= 0");
  p.Require(max_run >= 0, "max_run must be >= 0 (0 = no limit)");
  p.ThrowIfAny();
}

int FillHolesAlongRows(cv::Mat1f& disparity, const HoleFillOptions& options, int threads) {
  options.Check();
  std::atomic<int> filled{0};
  ParallelFor(disparity.rows, threads, [&](int begin, int end) {
    int n = 0;
    for (int v = begin; v < end; ++v) n += FillLine(disparity[v], disparity.cols, 1, options);
    filled += n;
  }, 16);
  return filled.load();
}

int FillHolesAlongColumns(cv::Mat1f& disparity, const HoleFillOptions& options, int threads) {
  options.Check();
  std::atomic<int> filled{0};
  const ptrdiff_t stride = disparity.step1();
  ParallelFor(disparity.cols, threads, [&](int begin, int end) {
    int n = 0;
    for (int u = begin; u < end; ++u) n += FillLine(disparity[0] + u, disparity.rows, stride, options);
    filled += n;
  }, 64);
  return filled.load();
}

}  // namespace vitrine::stereo
