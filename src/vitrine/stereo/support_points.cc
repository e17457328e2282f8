#include "vitrine/stereo/support_points.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace vitrine::stereo {
namespace {

constexpr int kWindow[5][2] = {{0, 0}, {-2, -2}, {2, -2}, {-2, 2}, {2, 2}};
constexpr int kMargin = 2;  // window reach beyond the centre

// Full-range costs cost[i] (d = d_min + i, i < n): the SAD of the 5 window descriptors of
// `ref` at (u, v) against `other` at u + direction * d. Scalar reference.
void WindowCostsScalar(const DescriptorImage& ref, const DescriptorImage& other, int u, int v, int direction, int d_min,
                       int n, int32_t* cost) {
  for (int i = 0; i < n; ++i) cost[i] = 0;
  for (const auto& off : kWindow) {
    const int uu = u + off[0], vv = v + off[1];
    const uint8_t* a = ref.at(uu, vv);
    for (int i = 0; i < n; ++i) {
      const uint8_t* b = other.at(uu + direction * (d_min + i), vv);
      int sum = 0;
      for (int k = 0; k < kDescriptorBytes; ++k) sum += a[k] > b[k] ? a[k] - b[k] : b[k] - a[k];
      cost[i] += sum;
    }
  }
}

#if defined(__x86_64__)
#pragma GCC diagnostic ignored "-Wpsabi"  // internal functions only
// 8 disparities per step, the 5 windows summed in registers: each window's 8 candidate
// descriptors are 128 contiguous bytes of the other row (ascending or descending d).
// Writes cost[0 .. round_up(n, 8)); reads up to 7 descriptors beyond the range, which
// the descriptor guards / adjacent rows keep inside the allocation.
__attribute__((target("avx2"))) void WindowCostsAvx2(const DescriptorImage& ref, const DescriptorImage& other, int u, int v,
                                                     int direction, int d_min, int n, int32_t* cost) {
  __m256i r[5];
  const uint8_t* base[5];
  for (int k = 0; k < 5; ++k) {
    const int uu = u + kWindow[k][0], vv = v + kWindow[k][1];
    r[k] = _mm256_broadcastsi128_si256(_mm_load_si128(reinterpret_cast<const __m128i*>(ref.at(uu, vv))));
    // Lowest address of the first chunk's 8 descriptors.
    base[k] = direction < 0 ? other.at(uu - d_min - 7, vv) : other.at(uu + d_min, vv);
  }
  const ptrdiff_t step = direction < 0 ? -8 * kDescriptorBytes : 8 * kDescriptorBytes;
  // Packed lanes hold descriptors [0 2 4 6 1 3 5 7] of the block; reorder to ascending d.
  const __m256i order = direction < 0 ? _mm256_setr_epi32(7, 3, 6, 2, 5, 1, 4, 0) : _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
  for (int i0 = 0; i0 < n; i0 += 8) {
    const ptrdiff_t off = (i0 / 8) * step;
    __m256i acc0 = _mm256_setzero_si256(), acc1 = acc0, acc2 = acc0, acc3 = acc0;
    for (int k = 0; k < 5; ++k) {
      const __m256i* p = reinterpret_cast<const __m256i*>(base[k] + off);
      acc0 = _mm256_add_epi32(acc0, _mm256_sad_epu8(r[k], _mm256_loadu_si256(p + 0)));
      acc1 = _mm256_add_epi32(acc1, _mm256_sad_epu8(r[k], _mm256_loadu_si256(p + 1)));
      acc2 = _mm256_add_epi32(acc2, _mm256_sad_epu8(r[k], _mm256_loadu_si256(p + 2)));
      acc3 = _mm256_add_epi32(acc3, _mm256_sad_epu8(r[k], _mm256_loadu_si256(p + 3)));
    }
    // Half-sums are < 5 * 2040 < 2^15: pack to 16 bits twice and add the halves.
    const __m256i q = _mm256_packs_epi32(_mm256_packs_epi32(acc0, acc1), _mm256_packs_epi32(acc2, acc3));
    const __m256i c = _mm256_permutevar8x32_epi32(_mm256_madd_epi16(q, _mm256_set1_epi16(1)), order);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(cost + i0), c);
  }
}

__attribute__((target("avx2"))) inline int32_t MinAvx2(const int32_t* c, int n) {
  __m256i m = _mm256_set1_epi32(std::numeric_limits<int32_t>::max());
  for (int i = 0; i < n; i += 8) m = _mm256_min_epi32(m, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c + i)));
  __m128i h = _mm_min_epi32(_mm256_castsi256_si128(m), _mm256_extracti128_si256(m, 1));
  h = _mm_min_epi32(h, _mm_shuffle_epi32(h, _MM_SHUFFLE(1, 0, 3, 2)));
  h = _mm_min_epi32(h, _mm_shuffle_epi32(h, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(h);
}

// best = first index of the minimum of c[0, n); second = minimum over |i - best| > 1.
// c must have room for round_up(n, 8) entries; the tail is overwritten with INT_MAX.
__attribute__((target("avx2"))) void BestAndSecondAvx2(int32_t* c, int n, int& best, int32_t& second) {
  const int padded = (n + 7) / 8 * 8;
  for (int i = n; i < padded; ++i) c[i] = std::numeric_limits<int32_t>::max();
  const int32_t m = MinAvx2(c, padded);
  const __m256i mv = _mm256_set1_epi32(m);
  best = 0;
  for (int i = 0; i < padded; i += 8) {
    const int mask = _mm256_movemask_ps(
        _mm256_castsi256_ps(_mm256_cmpeq_epi32(mv, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(c + i)))));
    if (mask) {
      best = i + __builtin_ctz(mask);
      break;
    }
  }
  int32_t saved[3];
  for (int k = 0; k < 3; ++k) {
    const int i = best - 1 + k;
    if (i >= 0 && i < n) saved[k] = c[i], c[i] = std::numeric_limits<int32_t>::max();
  }
  second = MinAvx2(c, padded);
  for (int k = 0; k < 3; ++k) {
    const int i = best - 1 + k;
    if (i >= 0 && i < n) c[i] = saved[k];
  }
}
#endif

// Cost of `ref` (u, v) against `other` for disparities d_min..d_max (direction -1: other
// at u - d, i.e. ref is the left image; +1: other at u + d). Returns the best disparity
// or -1 when unique/valid matching is impossible.
int BestMatch(const DescriptorImage& ref, const DescriptorImage& other, int u, int v, int direction,
              const SupportOptions& o, std::vector<int32_t>& cost) {
  const int w = ref.width();
  int dmax = o.disp_max;
  if (direction < 0) dmax = std::min(dmax, u - kMargin);
  else dmax = std::min(dmax, w - 1 - kMargin - u);
  const int n = dmax - o.disp_min + 1;
  if (n < 3) return -1;
  cost.resize(static_cast<size_t>(n + 8));
#if defined(__x86_64__)
  if (ActiveSimdLevel() == SimdLevel::kAvx2) WindowCostsAvx2(ref, other, u, v, direction, o.disp_min, n, cost.data());
  else
#endif
    WindowCostsScalar(ref, other, u, v, direction, o.disp_min, n, cost.data());
  int32_t* c = cost.data();
  int best = 0;
  int32_t second = std::numeric_limits<int32_t>::max();
#if defined(__x86_64__)
  if (ActiveSimdLevel() == SimdLevel::kAvx2) {
    BestAndSecondAvx2(c, n, best, second);
  } else
#endif
  {
    for (int i = 1; i < n; ++i)
      if (c[i] < c[best]) best = i;
    for (int i = 0; i < best - 1; ++i) second = std::min(second, c[i]);
    for (int i = best + 2; i < n; ++i) second = std::min(second, c[i]);
  }
  if (second == std::numeric_limits<int32_t>::max()) return -1;
  if (!(c[best] < o.uniqueness * second)) return -1;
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
    std::vector<int32_t> cost;
    for (int i = begin; i < end; ++i) {
      const int v = kMargin + i * o.step;
      for (int j = 0; j < cols; ++j) {
        const int u = kMargin + j * o.step;
        if (left.Texture(u, v) < o.texture) continue;
        const int d = BestMatch(left, right, u, v, -1, o, cost);
        if (d < 0) continue;
        const int ur = u - d;
        if (right.Texture(ur, v) < o.texture) continue;
        const int d2 = BestMatch(right, left, ur, v, +1, o, cost);
        if (d2 < 0 || std::abs(d2 - d) > o.lr_threshold) continue;
        grid.disp(i, j) = static_cast<float>(d);
      }
    }
  });
  return grid;
}

int RemoveInconsistentSupports(SupportGrid& grid, const SupportOptions& o) {
  // On a copy padded by the window radius with "no support" (-1), so the window needs no
  // bounds checks and the row loops vectorise.
  const int r = o.incon_window;
  const int rows = grid.disp.rows, cols = grid.disp.cols;
  const int pc = cols + 2 * r;
  std::vector<float> src(static_cast<size_t>(rows + 2 * r) * pc, -1.f);
  for (int i = 0; i < rows; ++i) std::memcpy(&src[static_cast<size_t>(i + r) * pc + r], grid.disp[i], sizeof(float) * cols);
  const float thr = static_cast<float>(o.incon_threshold);
  int removed = 0;
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) {
      const float d = src[static_cast<size_t>(i + r) * pc + j + r];
      if (d < 0) continue;
      int support = -1;  // the centre itself always matches
      for (int ii = 0; ii <= 2 * r; ++ii) {
        const float* row = &src[static_cast<size_t>(i + ii) * pc + j];
        for (int jj = 0; jj <= 2 * r; ++jj) support += (row[jj] >= 0.f) & (std::abs(row[jj] - d) <= thr);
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
