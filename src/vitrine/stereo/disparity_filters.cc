#include "vitrine/stereo/disparity_filters.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <utility>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/stereo/descriptor.h"  // ActiveSimdLevel

#if defined(__x86_64__)
#include <immintrin.h>
#pragma GCC diagnostic ignored "-Wpsabi"  // internal functions only: no vector ABI crosses a TU boundary
#define VITRINE_FILTERS_AVX2 1
#endif

namespace vitrine::stereo {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
inline bool Valid(float d) { return std::isfinite(d); }

void RequireGuide(const cv::Mat1f& disparity, const cv::Mat& gray, const char* what) {
  if (gray.type() != CV_8UC1 || gray.size() != disparity.size())
    throw InputError(what, "guide image must be 8-bit grey with the disparity map's size");
}

bool UseAvx2() {
#ifdef VITRINE_FILTERS_AVX2
  return ActiveSimdLevel() == SimdLevel::kAvx2;
#else
  return false;
#endif
}

// Full-image temporaries live here between calls on the same thread: fresh multi-MB
// allocations cost page faults on every frame, more than the filters themselves.
template <class T>
std::vector<T>& Scratch(int slot, size_t n) {
  thread_local std::vector<T> buffers[8];
  auto& b = buffers[slot];
  if (b.size() < n) b.resize(n);
  return b;
}

// floor(x) for |x| < 2^31 without the libm call.
inline int FloorInt(float x) {
  const int t = static_cast<int>(x);
  return static_cast<float>(t) > x ? t - 1 : t;
}

}  // namespace

int RemoveSmallSegments(cv::Mat1f& disparity, int min_size, float similarity, int threads) {
  if (min_size <= 1) return 0;
  const int w = disparity.cols, h = disparity.rows;
  // The map is copied into a frame one pixel wider on every side, marked visited, so
  // neighbours need neither bounds checks nor divisions. Pixels are named by their index
  // p in the frame; a segment by the index of its first pixel in raster order.
  const int pw = w + 2;
  const size_t n = static_cast<size_t>(pw) * (h + 2);
  std::vector<uint8_t>& visited = Scratch<uint8_t>(0, n);
  std::vector<float>& val = Scratch<float>(1, n);
  std::vector<int>& work = Scratch<int>(2, n);   // per stripe: its rows' slice is its work list
  std::vector<int>& label = Scratch<int>(3, n);  // segment of each valid pixel
  std::vector<int>& size = Scratch<int>(4, n);   // pixels per segment (at the segment's name)
  // Segments are first grown inside horizontal stripes (in parallel), then joined across
  // stripe borders (serially, union-find); sizes are summed per joined segment. The result
  // does not depend on the stripes: segments are the connected components either way.
  const int nthreads = ResolveThreadCount(threads);
  const int stripes = nthreads == 1 ? 1 : std::max(1, std::min(nthreads * 2, h / 16));
  auto stripe_row = [&](int s) { return static_cast<int>(static_cast<long long>(h) * s / stripes); };
  struct Segment {
    int name, first;  // first: where its pixels start in `work`
  };
  std::vector<std::vector<Segment>> names(stripes);
  ParallelFor(stripes, threads, [&](int begin, int end) {
    for (int s = begin; s < end; ++s) {
      const int r0 = stripe_row(s), r1 = stripe_row(s + 1);
      for (int v = r0 - (s == 0); v < r1 + (s == stripes - 1); ++v) {  // frame rows with the outer stripes
        const size_t o = static_cast<size_t>(v + 1) * pw;
        if (v < 0 || v >= h) {
          std::fill(&visited[o], &visited[o] + pw, 1);
          continue;
        }
        const float* row = disparity[v];
        std::memcpy(&val[o + 1], row, sizeof(float) * w);
        visited[o] = visited[o + pw - 1] = 1;
        for (int u = 0; u < w; ++u) visited[o + 1 + u] = !Valid(row[u]);  // invalid pixels join nothing
      }
      const int lo = (r0 + 1) * pw, hi = (r1 + 1) * pw;  // this stripe's pixels
      int used = 0;  // this stripe's pixels listed in work[lo, lo + used)
      for (int start = lo; start < hi; ++start) {
        if (visited[start]) continue;
        int* seg = &work[lo + used];
        int top = 0;
        seg[top++] = start;
        visited[start] = 1;
        for (int i = 0; i < top; ++i) {
          const int p = seg[i];
          label[p] = start;
          const float d = val[p];
          for (const int q : {p - 1, p + 1, p - pw, p + pw}) {
            if (q < lo || q >= hi || visited[q] || !(std::abs(val[q] - d) <= similarity)) continue;
            visited[q] = 1;
            seg[top++] = q;
          }
        }
        size[start] = top;
        names[s].push_back({start, lo + used});
        used += top;
      }
    }
  });
  // Join across stripe borders; the smaller name becomes the root (deterministic).
  std::vector<int>& parent = Scratch<int>(5, n);
  for (const auto& list : names)
    for (const Segment& g : list) parent[g.name] = g.name;
  auto find = [&](int a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (int s = 1; s < stripes; ++s) {
    const int r = stripe_row(s);  // first row of stripe s; row r - 1 ends stripe s - 1
    for (int u = 0; u < w; ++u) {
      const int a = r * pw + u + 1, b = a + pw;  // frame indices of (r - 1, u) and (r, u)
      if (!Valid(val[a]) || !Valid(val[b]) || !(std::abs(val[a] - val[b]) <= similarity)) continue;
      const int x = find(label[a]), y = find(label[b]);
      if (x != y) parent[std::max(x, y)] = std::min(x, y);
    }
  }
  std::vector<int>& total = Scratch<int>(6, n);
  for (const auto& list : names)
    for (const Segment& g : list) total[g.name] = 0;
  for (const auto& list : names)
    for (const Segment& g : list) total[find(g.name)] += size[g.name];
  // Invalidate the pixels of small segments (from the pixel lists: no pass over the map).
  std::atomic<int> removed{0};
  ParallelFor(stripes, threads, [&](int begin, int end) {
    int count = 0;
    for (int s = begin; s < end; ++s)
      for (const Segment& g : names[s]) {
        int a = g.name;
        while (parent[a] != a) a = parent[a];  // read-only here
        if (total[a] >= min_size) continue;
        for (int i = 0; i < size[g.name]; ++i) {
          const int p = work[g.first + i];
          disparity(p / pw - 1, p % pw - 1) = kInf;
        }
        count += size[g.name];
      }
    removed += count;
  });
  return removed.load();
}

int LeftRightCheck(cv::Mat1f& left, cv::Mat1f& right, float threshold, int threads) {
  if (left.size() != right.size()) throw InputError("left/right check", "left and right maps differ in size");
  const int w = left.cols;
  std::atomic<int> removed{0};
  // Rows are independent: each chunk keeps copies of its current row of both maps, so
  // every test sees the unchecked values.
  ParallelFor(left.rows, threads, [&](int begin, int end) {
    std::vector<float> l0(w), r0(w);
    int count = 0;
    for (int v = begin; v < end; ++v) {
      float* lrow = left[v];
      float* rrow = right[v];
      std::memcpy(l0.data(), lrow, sizeof(float) * w);
      std::memcpy(r0.data(), rrow, sizeof(float) * w);
      for (int u = 0; u < w; ++u) {
        const float d = l0[u];
        if (Valid(d)) {
          const int ur = FloorInt(u - d + 0.5f);
          if (ur < 0 || ur >= w || !Valid(r0[ur]) || std::abs(r0[ur] - d) > threshold) {
            lrow[u] = kInf;
            ++count;
          }
        }
        const float e = r0[u];
        if (Valid(e)) {
          const int ul = FloorInt(u + e + 0.5f);
          if (ul < 0 || ul >= w || !Valid(l0[ul]) || std::abs(l0[ul] - e) > threshold) {
            rrow[u] = kInf;
            ++count;
          }
        }
      }
    }
    removed += count;
  }, 8);
  return removed.load();
}

namespace {

// One pass of the adaptive mean: dst(p) = weighted mean of src over p + k*step,
// k in [-r, r], for valid neighbours within max_diff of src(p). `src_at(k)` / `gray_at(k)`
// give the row pointers (already shifted by k*step) or nullptr when outside the image.
// Scalar reference; the AVX2 version does the same operations per lane.
struct MeanPass {
  const float* lut;
  int radius;
  float max_diff;
};

void MeanRowScalar(const MeanPass& m, const float* const* src, const uint8_t* const* gray, float* dst, int n) {
  const float* c = src[m.radius];
  const uint8_t* gc = gray[m.radius];
  for (int u = 0; u < n; ++u) {
    const float d = c[u];
    if (!Valid(d)) {
      dst[u] = d;
      continue;
    }
    float sum = d, wsum = 1;
    for (int k = 0; k <= 2 * m.radius; ++k) {
      if (k == m.radius || src[k] == nullptr) continue;
      const float e = src[k][u];
      if (!Valid(e) || std::abs(e - d) > m.max_diff) continue;
      const float wt = m.lut[std::abs(int(gray[k][u]) - int(gc[u]))];
      sum += wt * e;
      wsum += wt;
    }
    dst[u] = sum / wsum;
  }
}

#ifdef VITRINE_FILTERS_AVX2
__attribute__((target("avx2"))) void MeanRowAvx2(const MeanPass& m, const float* const* src, const uint8_t* const* gray,
                                                 float* dst, int n) {
  const float* c = src[m.radius];
  const uint8_t* gc = gray[m.radius];
  const __m256 inf = _mm256_set1_ps(kInf), abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256 max_diff = _mm256_set1_ps(m.max_diff);
  int u = 0;
  for (; u + 8 <= n; u += 8) {
    const __m256 d = _mm256_loadu_ps(c + u);
    const __m256i g0 = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(gc + u)));
    __m256 sum = d, wsum = _mm256_set1_ps(1.f);
    for (int k = 0; k <= 2 * m.radius; ++k) {
      if (k == m.radius || src[k] == nullptr) continue;
      const __m256 e = _mm256_loadu_ps(src[k] + u);
      const __m256i g = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(gray[k] + u)));
      const __m256 wt = _mm256_i32gather_ps(m.lut, _mm256_abs_epi32(_mm256_sub_epi32(g, g0)), 4);
      // ok = valid(e) && !(|e - d| > max_diff)  (d is finite in the lanes that are kept)
      const __m256 ok = _mm256_and_ps(_mm256_cmp_ps(_mm256_and_ps(e, abs_mask), inf, _CMP_LT_OQ),
                                      _mm256_cmp_ps(_mm256_and_ps(_mm256_sub_ps(e, d), abs_mask), max_diff, _CMP_LE_OQ));
      sum = _mm256_blendv_ps(sum, _mm256_add_ps(sum, _mm256_mul_ps(wt, e)), ok);
      wsum = _mm256_blendv_ps(wsum, _mm256_add_ps(wsum, wt), ok);
    }
    const __m256 valid = _mm256_cmp_ps(_mm256_and_ps(d, abs_mask), inf, _CMP_LT_OQ);
    _mm256_storeu_ps(dst + u, _mm256_blendv_ps(d, _mm256_div_ps(sum, wsum), valid));
  }
  if (u < n) {
    const float* s[64];
    const uint8_t* g[64];
    for (int k = 0; k <= 2 * m.radius; ++k) s[k] = src[k] ? src[k] + u : nullptr, g[k] = gray[k] ? gray[k] + u : nullptr;
    MeanRowScalar(m, s, g, dst + u, n - u);
  }
}
#endif

void MeanRow(bool avx2, const MeanPass& m, const float* const* src, const uint8_t* const* gray, float* dst, int n) {
#ifdef VITRINE_FILTERS_AVX2
  if (avx2) return MeanRowAvx2(m, src, gray, dst, n);
#endif
  MeanRowScalar(m, src, gray, dst, n);
}

}  // namespace

void AdaptiveMeanFilter(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma_intensity, float max_diff,
                        int threads) {
  RequireGuide(disparity, gray, "adaptive mean filter");
  if (radius <= 0) return;
  if (radius > 31) throw InputError("adaptive mean filter", "radius must be <= 31");
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = static_cast<float>(std::exp(-i / std::max(1e-6, sigma_intensity)));
  const int w = disparity.cols, h = disparity.rows;
  const bool avx2 = UseAvx2();
  const MeanPass m{lut, radius, max_diff};
  // Pass 1 (horizontal) into tmp, pass 2 (vertical) from tmp back into the map. Rows of
  // pass 1 are padded with +inf (invalid) so the neighbours need no bounds checks.
  const int pw = w + 2 * radius;
  std::vector<float>& tmp = Scratch<float>(0, static_cast<size_t>(w) * h);
  ParallelFor(h, threads, [&](int begin, int end) {
    std::vector<float> row(pw, kInf);
    std::vector<uint8_t> grow(pw, 0);
    const float* s[64];
    const uint8_t* g[64];
    for (int v = begin; v < end; ++v) {
      std::memcpy(row.data() + radius, disparity[v], sizeof(float) * w);
      std::memcpy(grow.data() + radius, gray.ptr<uint8_t>(v), w);
      for (int k = 0; k <= 2 * radius; ++k) s[k] = row.data() + k, g[k] = grow.data() + k;
      MeanRow(avx2, m, s, g, &tmp[static_cast<size_t>(v) * w], w);
    }
  }, 4);
  ParallelFor(h, threads, [&](int begin, int end) {
    const float* s[64];
    const uint8_t* g[64];
    for (int v = begin; v < end; ++v) {
      for (int k = 0; k <= 2 * radius; ++k) {
        const int y = v + k - radius;
        const bool inside = y >= 0 && y < h;
        s[k] = inside ? &tmp[static_cast<size_t>(y) * w] : nullptr;
        g[k] = inside ? gray.ptr<uint8_t>(y) : nullptr;
      }
      MeanRow(avx2, m, s, g, disparity[v], w);
    }
  }, 4);
}

namespace {

// Median of 9 (Paeth / Devillard's 19-exchange network); min/max written as a < b ? a : b
// and a < b ? b : a, which is what the vector min/max instructions compute.
template <class T, class Min, class Max>
inline T Median9(T* p, Min mn, Max mx) {
  auto s = [&](int a, int b) {
    const T lo = mn(p[a], p[b]), hi = mx(p[a], p[b]);
    p[a] = lo, p[b] = hi;
  };
  s(1, 2), s(4, 5), s(7, 8), s(0, 1), s(3, 4), s(6, 7), s(1, 2), s(4, 5), s(7, 8), s(0, 3), s(5, 8), s(4, 7), s(3, 6),
      s(1, 4), s(2, 5), s(4, 7), s(4, 2), s(6, 4), s(4, 2);
  return p[4];
}

inline float MedianValidGeneric(const std::vector<float>& src, int w, int h, int u, int v, int radius, float* vals) {
  int n = 0;
  for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y) {
    const float* row = &src[static_cast<size_t>(y) * w];
    for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x)
      if (Valid(row[x])) vals[n++] = row[x];
  }
  std::nth_element(vals, vals + n / 2, vals + n);
  return vals[n / 2];
}

#ifdef VITRINE_FILTERS_AVX2
// 3x3 medians of 8 pixels whose windows are all valid.
__attribute__((target("avx2"))) inline __m256 Median9Avx2(const float* r0, const float* r1, const float* r2) {
  __m256 p[9];
  const float* rows[3] = {r0, r1, r2};
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x) p[y * 3 + x] = _mm256_loadu_ps(rows[y] + x - 1);
  // (a lambda would not inherit the target attribute)
#define VITRINE_SORT2(a, b)                                                  \
  do {                                                                       \
    const __m256 lo_ = _mm256_min_ps(p[a], p[b]), hi_ = _mm256_max_ps(p[a], p[b]); \
    p[a] = lo_, p[b] = hi_;                                                  \
  } while (0)
  VITRINE_SORT2(1, 2); VITRINE_SORT2(4, 5); VITRINE_SORT2(7, 8); VITRINE_SORT2(0, 1); VITRINE_SORT2(3, 4);
  VITRINE_SORT2(6, 7); VITRINE_SORT2(1, 2); VITRINE_SORT2(4, 5); VITRINE_SORT2(7, 8); VITRINE_SORT2(0, 3);
  VITRINE_SORT2(5, 8); VITRINE_SORT2(4, 7); VITRINE_SORT2(3, 6); VITRINE_SORT2(1, 4); VITRINE_SORT2(2, 5);
  VITRINE_SORT2(4, 7); VITRINE_SORT2(4, 2); VITRINE_SORT2(6, 4); VITRINE_SORT2(4, 2);
#undef VITRINE_SORT2
  return p[4];
}

__attribute__((target("avx2"))) inline bool AllFinite8(const float* p) {
  const __m256 a = _mm256_and_ps(_mm256_loadu_ps(p), _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff)));
  return _mm256_movemask_ps(_mm256_cmp_ps(a, _mm256_set1_ps(kInf), _CMP_LT_OQ)) == 0xff;
}

// Row v (1 <= v < h - 1) of the 3x3 median in blocks of 8 pixels; returns where the
// scalar loop continues.
__attribute__((target("avx2"))) int MedianRowAvx2(const std::vector<float>& src, int w, int h, int v, float* dst,
                                                  float* vals) {
  const float* c = &src[static_cast<size_t>(v) * w];
  const float* a = c - w;
  const float* b = c + w;
  int u = 1;
  for (; u + 9 <= w; u += 8) {
    if (AllFinite8(a + u - 1) && AllFinite8(a + u + 1) && AllFinite8(c + u - 1) && AllFinite8(c + u + 1) &&
        AllFinite8(b + u - 1) && AllFinite8(b + u + 1)) {
      _mm256_storeu_ps(dst + u, Median9Avx2(a + u, c + u, b + u));
    } else {
      for (int x = u; x < u + 8; ++x)
        if (Valid(c[x])) dst[x] = MedianValidGeneric(src, w, h, x, v, 1, vals);
    }
  }
  if (Valid(c[0])) dst[0] = MedianValidGeneric(src, w, h, 0, v, 1, vals);
  return u;
}
#endif

}  // namespace

void MedianFilterValid(cv::Mat1f& disparity, int radius, int threads) {
  if (radius <= 0) return;
  const int w = disparity.cols, h = disparity.rows;
  std::vector<float>& src = Scratch<float>(0, static_cast<size_t>(w) * h);
  for (int v = 0; v < h; ++v) std::memcpy(&src[static_cast<size_t>(v) * w], disparity[v], sizeof(float) * w);
  const bool avx2 = UseAvx2();
  // A full 3x3 window (most pixels of a dense map) takes the sorting network; any other
  // window collects its valid values. Both give the (n/2)-th smallest valid value.
  ParallelFor(h, threads, [&](int begin, int end) {
    std::vector<float> vals(static_cast<size_t>(2 * radius + 1) * (2 * radius + 1));
    auto mn = [](float a, float b) { return a < b ? a : b; };
    auto mx = [](float a, float b) { return a > b ? a : b; };
    for (int v = begin; v < end; ++v) {
      const float* c = &src[static_cast<size_t>(v) * w];
      float* dst = disparity[v];
      const bool rows_inside = radius == 1 && v > 0 && v + 1 < h;
      int u = 0;
#ifdef VITRINE_FILTERS_AVX2
      if (avx2 && rows_inside) u = MedianRowAvx2(src, w, h, v, dst, vals.data());
#endif
      for (; u < w; ++u) {
        if (!Valid(c[u])) continue;
        if (rows_inside && u > 0 && u + 1 < w) {
          float p[9];
          bool all = true;
          for (int y = -1; y <= 1; ++y)
            for (int x = -1; x <= 1; ++x) {
              const float e = c[y * w + u + x];
              p[(y + 1) * 3 + x + 1] = e;
              all = all && Valid(e);
            }
          if (all) {
            dst[u] = Median9(p, mn, mx);
            continue;
          }
        }
        dst[u] = MedianValidGeneric(src, w, h, u, v, radius, vals.data());
      }
    }
  }, 4);
}

namespace {

// Sliding min and max of the valid values (invalid: +inf for the min, -inf for the max)
// over [x - r, x + r], clipped to [0, n).
void RangeRow(const float* in, float* lo, float* hi, int n, int r) {
  for (int x = 0; x < n; ++x) {
    float a = kInf, b = -kInf;
    for (int k = std::max(0, x - r); k <= std::min(n - 1, x + r); ++k) {
      const float e = in[k];
      if (Valid(e)) a = std::min(a, e), b = std::max(b, e);
    }
    lo[x] = a;
    hi[x] = b;
  }
}

// Weighted median with integer weights: the smallest value v with 2 * W(<= v) >= total,
// found by quickselect (exact, independent of the order of the values).
float WeightedMedian(float* val, int32_t* wt, int n, int64_t total, float first_pivot) {
  int64_t target = total;  // compare 2 * weight with this
  float pivot = first_pivot;
  for (;;) {
    // Three-way partition around pivot: [0, a) < pivot, [a, b) == pivot, [b, n) > pivot.
    int a = 0, b = 0;
    int64_t wl = 0, we = 0;
    for (int i = 0; i < n; ++i) {
      if (val[i] < pivot) {
        wl += wt[i];
        std::swap(val[i], val[b]), std::swap(wt[i], wt[b]);
        std::swap(val[b], val[a]), std::swap(wt[b], wt[a]);
        ++a, ++b;
      } else if (val[i] == pivot) {
        we += wt[i];
        std::swap(val[i], val[b]), std::swap(wt[i], wt[b]);
        ++b;
      }
    }
    if (2 * wl >= target && a > 0) {
      n = a;
    } else if (2 * (wl + we) >= target || b == n) {
      return pivot;
    } else {
      target -= 2 * (wl + we);
      std::memmove(val, val + b, sizeof(float) * (n - b));
      std::memmove(wt, wt + b, sizeof(int32_t) * (n - b));
      n -= b;
    }
    // Next pivot: median of three (first, middle, last).
    float x = val[0], y = val[n / 2], z = val[n - 1];
    if (x > y) std::swap(x, y);
    if (y > z) std::swap(y, z);
    if (x > y) std::swap(x, y);
    pivot = y;
  }
}

#ifdef VITRINE_FILTERS_AVX2
// Whether the weighted median of a window (radius <= 3) is its centre value c: with the
// integer weights this is exactly 2 W(< c) < total <= 2 W(<= c), tested without
// collecting the window. rows[k] / grows[k]: the window's rows (padded, starting at the
// window's first column; invalid = +inf).
__attribute__((target("avx2"))) bool CentreIsMedianAvx2(const float* const* rows, const uint8_t* const* grows, int nrows,
                                                        int radius, float c, int gc, const int32_t* lut) {
  const __m256i lanes = _mm256_cmpgt_epi32(_mm256_set1_epi32(2 * radius + 1), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256 cv = _mm256_set1_ps(c), inf = _mm256_set1_ps(kInf);
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256i g0 = _mm256_set1_epi32(gc);
  __m256i wl = _mm256_setzero_si256(), we = wl, tot = wl;
  for (int k = 0; k < nrows; ++k) {
    const __m256 e = _mm256_loadu_ps(rows[k]);
    const __m256i g = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(grows[k])));
    const __m256i valid = _mm256_and_si256(lanes, _mm256_castps_si256(_mm256_cmp_ps(_mm256_and_ps(e, abs_mask), inf, _CMP_LT_OQ)));
    const __m256i wt = _mm256_and_si256(_mm256_i32gather_epi32(lut, _mm256_abs_epi32(_mm256_sub_epi32(g, g0)), 4), valid);
    tot = _mm256_add_epi32(tot, wt);
    wl = _mm256_add_epi32(wl, _mm256_and_si256(wt, _mm256_castps_si256(_mm256_cmp_ps(e, cv, _CMP_LT_OQ))));
    we = _mm256_add_epi32(we, _mm256_and_si256(wt, _mm256_castps_si256(_mm256_cmp_ps(e, cv, _CMP_EQ_OQ))));
  }
  alignas(32) int32_t a[8], b[8], t[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(a), wl);
  _mm256_store_si256(reinterpret_cast<__m256i*>(b), we);
  _mm256_store_si256(reinterpret_cast<__m256i*>(t), tot);
  int64_t sl = 0, se = 0, st = 0;
  for (int j = 0; j < 8; ++j) sl += a[j], se += b[j], st += t[j];
  return 2 * sl < st && 2 * (sl + se) >= st;
}

// The weighted median of the same window, all candidates at once: W_i = sum of the
// weights of values <= v_i (exact integers), result = min { v_i : 2 W_i >= total }. The
// same value the scalar quickselect finds.
__attribute__((target("avx2"))) float WindowMedianAvx2(const float* const* rows, const uint8_t* const* grows, int nrows,
                                                       int radius, int gc, const int32_t* lut) {
  const __m256i lanes = _mm256_cmpgt_epi32(_mm256_set1_epi32(2 * radius + 1), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256 inf = _mm256_set1_ps(kInf);
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256i g0 = _mm256_set1_epi32(gc);
  __m256 val[7];
  __m256i acc[7];
  alignas(32) float vj[56];
  alignas(32) int32_t wj[56];
  __m256i tot = _mm256_setzero_si256();
  for (int k = 0; k < nrows; ++k) {
    const __m256 e = _mm256_loadu_ps(rows[k]);
    const __m256i g = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(grows[k])));
    const __m256i valid = _mm256_and_si256(lanes, _mm256_castps_si256(_mm256_cmp_ps(_mm256_and_ps(e, abs_mask), inf, _CMP_LT_OQ)));
    const __m256i wt = _mm256_and_si256(_mm256_i32gather_epi32(lut, _mm256_abs_epi32(_mm256_sub_epi32(g, g0)), 4), valid);
    val[k] = _mm256_blendv_ps(inf, e, _mm256_castsi256_ps(valid));
    acc[k] = _mm256_setzero_si256();
    tot = _mm256_add_epi32(tot, wt);
    _mm256_store_ps(vj + 8 * k, val[k]);
    _mm256_store_si256(reinterpret_cast<__m256i*>(wj + 8 * k), wt);
  }
  for (int j = 0; j < 8 * nrows; ++j) {
    if (wj[j] == 0) continue;  // invalid or zero weight: contributes nothing
    const __m256 v = _mm256_set1_ps(vj[j]);
    const __m256i wt = _mm256_set1_epi32(wj[j]);
    for (int k = 0; k < nrows; ++k)
      acc[k] = _mm256_add_epi32(acc[k], _mm256_and_si256(wt, _mm256_castps_si256(_mm256_cmp_ps(v, val[k], _CMP_LE_OQ))));
  }
  alignas(32) int32_t t[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(t), tot);
  int64_t total = 0;
  for (int j = 0; j < 8; ++j) total += t[j];
  // 2 W_i >= total, in 32 bits: W_i, total <= 49 * 65536 < 2^22.
  const __m256i half = _mm256_set1_epi32(static_cast<int32_t>(total));
  __m256 best = inf;
  for (int k = 0; k < nrows; ++k) {
    const __m256i ok = _mm256_cmpgt_epi32(_mm256_add_epi32(acc[k], acc[k]), _mm256_sub_epi32(half, _mm256_set1_epi32(1)));
    best = _mm256_min_ps(best, _mm256_blendv_ps(inf, val[k], _mm256_castsi256_ps(ok)));
  }
  __m128 m = _mm_min_ps(_mm256_castps256_ps128(best), _mm256_extractf128_ps(best, 1));
  m = _mm_min_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(1, 0, 3, 2)));
  m = _mm_min_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtss_f32(m);
}
#endif

}  // namespace

void EdgePreservingSmooth(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma, int threads) {
  RequireGuide(disparity, gray, "edge-preserving smoothing");
  if (radius <= 0) return;
  // Fixed-point weights (1.0 = 2^16): sums are exact integers, so the weighted median does
  // not depend on the order in which the window is visited.
  int32_t lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = static_cast<int32_t>(std::lround(65536.0 * std::exp(-(i * i) / (2 * sigma * sigma))));
  const int w = disparity.cols, h = disparity.rows;
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<float>& src = Scratch<float>(0, n);
  for (int v = 0; v < h; ++v) std::memcpy(&src[static_cast<size_t>(v) * w], disparity[v], sizeof(float) * w);
  // Window min/max of the valid values, separable: rows, then columns (row by row, so
  // the column pass reads memory in order).
  std::vector<float>& rlo = Scratch<float>(1, n);
  std::vector<float>& rhi = Scratch<float>(2, n);
  std::vector<float>& wlo = Scratch<float>(3, n);
  std::vector<float>& whi = Scratch<float>(4, n);
  ParallelFor(h, threads, [&](int begin, int end) {
    for (int v = begin; v < end; ++v) {
      const size_t o = static_cast<size_t>(v) * w;
      RangeRow(&src[o], &rlo[o], &rhi[o], w, radius);
    }
  }, 8);
  ParallelFor(h, threads, [&](int begin, int end) {
    for (int v = begin; v < end; ++v) {
      float* lo = &wlo[static_cast<size_t>(v) * w];
      float* hi = &whi[static_cast<size_t>(v) * w];
      std::fill(lo, lo + w, kInf);
      std::fill(hi, hi + w, -kInf);
      for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y) {
        const float* a = &rlo[static_cast<size_t>(y) * w];
        const float* b = &rhi[static_cast<size_t>(y) * w];
        for (int u = 0; u < w; ++u) lo[u] = std::min(lo[u], a[u]), hi[u] = std::max(hi[u], b[u]);
      }
    }
  }, 8);
  // Padded copies (+inf / 0 around) for the vector test of the common case "the centre
  // is the weighted median" (the result is then the value itself).
  const bool avx2 = UseAvx2() && radius <= 3;
  const int pw = w + radius + 8;
  std::vector<float>& psrc = Scratch<float>(5, avx2 ? static_cast<size_t>(pw) * h : 0);
  std::vector<uint8_t>& pgray = Scratch<uint8_t>(1, avx2 ? static_cast<size_t>(pw) * h : 0);
  if (avx2) {
    ParallelFor(h, threads, [&](int begin, int end) {
      for (int v = begin; v < end; ++v) {
        float* row = &psrc[static_cast<size_t>(v) * pw];
        uint8_t* grow = &pgray[static_cast<size_t>(v) * pw];
        std::fill(row, row + pw, kInf);
        std::fill(grow, grow + pw, 0);
        std::memcpy(row + radius, &src[static_cast<size_t>(v) * w], sizeof(float) * w);
        std::memcpy(grow + radius, gray.ptr<uint8_t>(v), w);
      }
    }, 8);
  }
  ParallelFor(h, threads, [&](int begin, int end) {
    const int cap = (2 * radius + 1) * (2 * radius + 1);
    const float* prow[8];
    const uint8_t* pgrow[8];
    std::vector<float> vals(cap);
    std::vector<int32_t> wts(cap);
    for (int v = begin; v < end; ++v) {
      const uint8_t* g = gray.ptr<uint8_t>(v);
      const size_t o = static_cast<size_t>(v) * w;
      for (int u = 0; u < w; ++u) {
        const float centre = src[o + u];
        if (!Valid(centre)) continue;
        // Where the window is flat (within 1 px) the weighted median cannot move the value
        // by more than that: skip (most pixels), keep the work for edges and outliers.
        if (whi[o + u] - wlo[o + u] < 1.f) continue;
#ifdef VITRINE_FILTERS_AVX2
        if (avx2) {
          int nrows = 0;
          for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y, ++nrows) {
            prow[nrows] = &psrc[static_cast<size_t>(y) * pw + u];
            pgrow[nrows] = &pgray[static_cast<size_t>(y) * pw + u];
          }
          if (CentreIsMedianAvx2(prow, pgrow, nrows, radius, centre, g[u], lut)) continue;
          disparity(v, u) = WindowMedianAvx2(prow, pgrow, nrows, radius, g[u], lut);
          continue;
        }
#endif
        int m = 0;
        int64_t total = 0;
        for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y) {
          const uint8_t* gy = gray.ptr<uint8_t>(y);
          const float* sy = &src[static_cast<size_t>(y) * w];
          for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x) {
            const float e = sy[x];
            if (!Valid(e)) continue;
            const int32_t wt = lut[std::abs(int(gy[x]) - int(g[u]))];
            vals[m] = e, wts[m] = wt, ++m;
            total += wt;
          }
        }
        disparity(v, u) = WeightedMedian(vals.data(), wts.data(), m, total, centre);
      }
    }
  }, 4);
}

}  // namespace vitrine::stereo
