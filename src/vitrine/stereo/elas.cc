#include "vitrine/stereo/elas.h"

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

std::vector<cv::Vec3f> ComputePlanes(const std::vector<SupportPoint>& p, const std::vector<Triangle>& triangles) {
  std::vector<cv::Vec3f> planes;
  planes.reserve(triangles.size());
  for (const auto& t : triangles) {
    const SupportPoint &a = p[t[0]], &b = p[t[1]], &c = p[t[2]];
    // Solve [u v 1] * [pa pb pc]^T = d for the 3 vertices (Cramer's rule, doubles).
    const double det = double(a.u) * (b.v - c.v) - double(a.v) * (b.u - c.u) + (double(b.u) * c.v - double(c.u) * b.v);
    if (std::abs(det) < 1e-12) {
      planes.emplace_back(0.f, 0.f, (a.d + b.d + c.d) / 3.f);
      continue;
    }
    const double pa = (double(a.d) * (b.v - c.v) - double(a.v) * (b.d - c.d) + (double(b.d) * c.v - double(c.d) * b.v)) / det;
    const double pb = (double(a.u) * (b.d - c.d) - double(a.d) * (b.u - c.u) + (double(b.u) * c.d - double(c.u) * b.d)) / det;
    const double pc = a.d - pa * a.u - pb * a.v;
    planes.emplace_back(static_cast<float>(pa), static_cast<float>(pb), static_cast<float>(pc));
  }
  return planes;
}

cv::Mat1i RasterizeTriangles(const std::vector<SupportPoint>& p, const std::vector<Triangle>& triangles, cv::Size size) {
  cv::Mat1i id;
  RasterizeTriangles(p, triangles, size, id);
  return id;
}

void RasterizeTriangles(const std::vector<SupportPoint>& p, const std::vector<Triangle>& triangles, cv::Size size,
                        cv::Mat1i& id) {
  id.create(size);
  id.setTo(-1);
  // ceil/floor without libm calls (exact for |x| < 2^62; coordinates are pixel-sized).
  auto ceil_i = [](double x) {
    const long long t = static_cast<long long>(x);
    return static_cast<double>(t) < x ? t + 1 : t;
  };
  auto floor_i = [](double x) {
    const long long t = static_cast<long long>(x);
    return static_cast<double>(t) > x ? t - 1 : t;
  };
  for (int ti = 0; ti < static_cast<int>(triangles.size()); ++ti) {
    const auto& t = triangles[ti];
    const double x[3] = {double(p[t[0]].u), double(p[t[1]].u), double(p[t[2]].u)};
    const double y[3] = {double(p[t[0]].v), double(p[t[1]].v), double(p[t[2]].v)};
    const int y0 = static_cast<int>(std::max<long long>(0, ceil_i(std::min({y[0], y[1], y[2]}))));
    const int y1 = static_cast<int>(std::min<long long>(size.height - 1, floor_i(std::max({y[0], y[1], y[2]}))));
    for (int v = y0; v <= y1; ++v) {
      double xl = std::numeric_limits<double>::infinity(), xr = -xl;
      for (int e = 0; e < 3; ++e) {
        const int f = (e + 1) % 3;
        const double ya = y[e], yb = y[f];
        if ((v < std::min(ya, yb)) || (v > std::max(ya, yb))) continue;
        if (ya == yb) {
          xl = std::min({xl, x[e], x[f]});
          xr = std::max({xr, x[e], x[f]});
        } else {
          const double xi = x[e] + (v - ya) * (x[f] - x[e]) / (yb - ya);
          xl = std::min(xl, xi);
          xr = std::max(xr, xi);
        }
      }
      const int u0 = static_cast<int>(std::max<long long>(0, ceil_i(xl - 1e-9)));
      const int u1 = static_cast<int>(std::min<long long>(size.width - 1, floor_i(xr + 1e-9)));
      int* row = id[v];
      for (int u = u0; u <= u1; ++u) row[u] = ti;
    }
  }
}

PlanePrior BuildPlanePrior(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size) {
  PlanePrior prior;
  BuildPlanePrior(points, triangles, size, prior);
  return prior;
}

void BuildPlanePrior(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size,
                     PlanePrior& out) {
  out.planes = ComputePlanes(points, triangles);
  RasterizeTriangles(points, triangles, size, out.triangle);
}

CandidateGrid BuildCandidateGrid(const std::vector<SupportPoint>& points, cv::Size size, int cell_size, int radius,
                                 int disp_min, int disp_max) {
  CandidateGrid grid;
  grid.cell_size = std::max(1, cell_size);
  grid.cols = (size.width + grid.cell_size - 1) / grid.cell_size;
  grid.rows = (size.height + grid.cell_size - 1) / grid.cell_size;
  const int range = disp_max - disp_min + 1;
  // Bit set of disparities per cell (64 per word), then OR-ed over the 8 neighbours.
  const int words = (range + 63) / 64;
  std::vector<uint64_t> own(static_cast<size_t>(grid.cols) * grid.rows * words, 0);
  for (const auto& p : points) {
    if (p.u < 0 || p.v < 0 || p.u >= size.width || p.v >= size.height) continue;
    const int cell = (p.v / grid.cell_size) * grid.cols + p.u / grid.cell_size;
    const int d = static_cast<int>(std::lround(p.d));
    for (int k = std::max(disp_min, d - radius); k <= std::min(disp_max, d + radius); ++k)
      own[static_cast<size_t>(cell) * words + (k - disp_min) / 64] |= uint64_t(1) << ((k - disp_min) % 64);
  }
  grid.cells.resize(static_cast<size_t>(grid.cols) * grid.rows);
  std::vector<uint64_t> merged(words);
  for (int i = 0; i < grid.rows; ++i)
    for (int j = 0; j < grid.cols; ++j) {
      std::fill(merged.begin(), merged.end(), 0);
      for (int ii = std::max(0, i - 1); ii <= std::min(grid.rows - 1, i + 1); ++ii)
        for (int jj = std::max(0, j - 1); jj <= std::min(grid.cols - 1, j + 1); ++jj) {
          const uint64_t* src = &own[(static_cast<size_t>(ii) * grid.cols + jj) * words];
          for (int k = 0; k < words; ++k) merged[k] |= src[k];
        }
      auto& list = grid.cells[i * grid.cols + j];
      list.clear();
      for (int k = 0; k < words; ++k)
        for (uint64_t bits = merged[k]; bits; bits &= bits - 1)
          list.push_back(static_cast<int16_t>(k * 64 + __builtin_ctzll(bits) + disp_min));
    }
  return grid;
}

CandidateGrid FullRangeCandidateGrid(cv::Size size, int cell_size, int disp_min, int disp_max) {
  CandidateGrid grid;
  grid.cell_size = std::max(1, cell_size);
  grid.cols = (size.width + grid.cell_size - 1) / grid.cell_size;
  grid.rows = (size.height + grid.cell_size - 1) / grid.cell_size;
  std::vector<int16_t> all;
  for (int d = disp_min; d <= disp_max; ++d) all.push_back(static_cast<int16_t>(d));
  grid.cells.assign(static_cast<size_t>(grid.cols) * grid.rows, all);
  return grid;
}

void DenseMatchOptions::Check() const {
  ProblemList p("dense matching options");
  p.Require(disp_min >= 0 && disp_max > disp_min, "need 0 <= disp_min < disp_max");
  p.Require(match_texture >= 0, "match_texture must be >= 0");
  p.Require(beta > 0, "beta must be > 0");
  p.Require(gamma > 0, "gamma must be > 0");
  p.Require(sigma > 0, "sigma must be > 0");
  p.Require(plane_radius >= 0, "plane_radius must be >= 0");
  p.ThrowIfAny();
}

namespace {

// Candidate lists of all cells, flattened (int32) for the vector kernel.
struct FlatCandidates {
  std::vector<int32_t> first, count;  // per cell
  std::vector<int32_t> d;             // per entry
};

FlatCandidates Flatten(const CandidateGrid& grid) {
  FlatCandidates f;
  const size_t n = grid.cells.size();
  f.first.resize(n), f.count.resize(n);
  size_t total = 0;
  for (const auto& cell : grid.cells) total += cell.size();
  f.d.reserve(total + 1);
  for (size_t c = 0; c < n; ++c) {
    f.first[c] = static_cast<int32_t>(f.d.size());
    f.count[c] = static_cast<int32_t>(grid.cells[c].size());
    f.d.insert(f.d.end(), grid.cells[c].begin(), grid.cells[c].end());
  }
  f.d.push_back(0);  // never empty: list pointers stay valid
  return f;
}

// Everything a row kernel needs besides the row index.
struct DenseContext {
  const DescriptorImage* ref;
  const DescriptorImage* other;
  const PlanePrior* prior;
  const CandidateGrid* grid;
  const FlatCandidates* flat;
  const DenseMatchOptions* o;
  const int32_t* table;   // prior energy per 1/16 px of |d - mu|; last entry = far prior
  int table_last;         // index of the far-prior entry
  int rank_shift;         // key = energy << rank_shift | rank (vector kernel)
  int grid_rank0;         // rank of the first grid candidate (plane window ranks come first)
  cv::Mat1f* out;
  // When the prior reaches its far value by 1/16 px index 64 and fits a byte, the vector
  // kernel looks it up with byte shuffles (4 x 16 entries) instead of a gather.
  bool byte_table = false;
  alignas(32) uint8_t table_bytes[4][32] = {};
};

constexpr int kSub = 16;  // prior table resolution: 1/16 px

inline int32_t PriorEnergy(const DenseContext& c, int d, float mu) {
  const float x = std::abs(static_cast<float>(d) - mu) * kSub;
  return x < static_cast<float>(c.table_last) ? c.table[static_cast<int>(x)] : c.table[c.table_last];
}

inline int ScalarSad(const uint8_t* a, const uint8_t* b) {
  int s = 0;
  for (int i = 0; i < kDescriptorBytes; ++i) s += a[i] > b[i] ? a[i] - b[i] : b[i] - a[i];
  return s;
}

template <bool kSimd>
inline int Sad(const uint8_t* a, const uint8_t* b) {
  if constexpr (kSimd) return DescriptorSadInline(a, b);
  else return ScalarSad(a, b);
}

// Round half away from zero (std::lround) without the libm call; |mu| is clamped so the
// conversion is defined (windows that far off are empty either way).
// The fraction mu - trunc(mu) is exact in float, so this equals lround for |mu| <= 1e8.
inline int RoundPrior(float mu) {
  const float m = std::min(std::max(mu, -1e8f), 1e8f);
  const int t = static_cast<int>(m);
  const float frac = m - static_cast<float>(t);
  return t + (frac >= 0.5f) - (frac <= -0.5f);
}

// Per-pixel setup shared by both kernels.
struct PixelSetup {
  int hi_lim, lo, hi, tri;
  float mu;
};

inline bool SetupPixel(const DenseContext& c, int u, int v, bool ref_is_left, PixelSetup& p) {
  const DenseMatchOptions& o = *c.o;
  const int w = c.ref->width();
  p.hi_lim = std::min(o.disp_max, ref_is_left ? u : w - 1 - u);
  if (p.hi_lim < o.disp_min) return false;
  p.lo = 1, p.hi = 0;  // plane window, empty by default
  p.mu = std::numeric_limits<float>::quiet_NaN();
  p.tri = c.prior->triangle(v, u);
  if (p.tri >= 0) {
    const cv::Vec3f& pl = c.prior->planes[p.tri];
    p.mu = pl[0] * u + pl[1] * v + pl[2];
    const int m = RoundPrior(p.mu);
    p.lo = std::max(o.disp_min, m - o.plane_radius);
    p.hi = std::min(p.hi_lim, m + o.plane_radius);
  }
  return true;
}

// V-shaped sub-pixel fit (suits SAD costs); only at a strict local minimum.
template <bool kSimd>
inline float Refine(const DenseContext& c, const uint8_t* f, const uint8_t* row_other, int u, int dir, int best_d,
                    int32_t best_e, const PixelSetup& p) {
  float result = static_cast<float>(best_d);
  const DenseMatchOptions& o = *c.o;
  if (o.subpixel && best_d > o.disp_min && best_d < p.hi_lim) {
    const bool has_plane = p.tri >= 0;
    auto energy = [&](int d) {
      return Sad<kSimd>(f, row_other + static_cast<ptrdiff_t>(u + dir * d) * kDescriptorBytes) +
             (has_plane ? PriorEnergy(c, d, p.mu) : 0);
    };
    const int32_t em = energy(best_d - 1), ep = energy(best_d + 1);
    const int32_t denom = std::max(em, ep) - best_e;
    if (denom > 0 && em >= best_e && ep >= best_e) result += 0.5f * static_cast<float>(em - ep) / static_cast<float>(denom);
  }
  return result;
}

// Reference kernel (scalar or SSE2 SAD): the first minimum of the energy over the plane
// window (ascending) then the cell's grid candidates (ascending, window excluded).
template <bool kSimd>
void DenseRowScalar(const DenseContext& c, int v, bool ref_is_left) {
  const DenseMatchOptions& o = *c.o;
  const int w = c.ref->width();
  const int dir = ref_is_left ? -1 : 1;
  const uint8_t* row_other = c.other->at(0, v);
  float* dst = (*c.out)[v];
  alignas(16) static constexpr uint8_t kFlat[kDescriptorBytes] = {128, 128, 128, 128, 128, 128, 128, 128,
                                                                  128, 128, 128, 128, 128, 128, 128, 128};
  for (int u = 0; u < w; ++u) {
    const uint8_t* f = c.ref->at(u, v);
    if (Sad<kSimd>(f, kFlat) < o.match_texture) continue;
    PixelSetup p;
    if (!SetupPixel(c, u, v, ref_is_left, p)) continue;
    const bool has_plane = p.tri >= 0;
    int32_t best_e = std::numeric_limits<int32_t>::max();
    int best_d = -1;
    auto sad_at = [&](int d) { return Sad<kSimd>(f, row_other + static_cast<ptrdiff_t>(u + dir * d) * kDescriptorBytes); };
    for (int d = p.lo; d <= p.hi; ++d) {
      const int32_t e = sad_at(d) + PriorEnergy(c, d, p.mu);
      if (e < best_e) best_e = e, best_d = d;
    }
    for (int16_t dc : c.grid->At(u, v)) {
      const int d = dc;
      if (d > p.hi_lim) break;
      if (d >= p.lo && d <= p.hi) continue;
      const int32_t e = sad_at(d) + (has_plane ? PriorEnergy(c, d, p.mu) : 0);
      if (e < best_e) best_e = e, best_d = d;
    }
    if (best_d >= 0) dst[u] = Refine<kSimd>(c, f, row_other, u, dir, best_d, best_e, p);
  }
}

#ifdef __x86_64__
#pragma GCC diagnostic ignored "-Wpsabi"  // internal functions only: no vector ABI crosses a TU boundary
#define VITRINE_AVX2 __attribute__((target("avx2"))) inline

// Vector kernel: 8 consecutive pixels of one candidate cell per step, one pixel per lane,
// so a candidate disparity d is one contiguous 128-byte block of the other row for all
// lanes (no gathers for the SADs). Lanes hold pixels in the order [0 2 4 6 1 3 5 7]: the
// order in which four 32-byte SADs pack into one vector.
constexpr int kLanePixel[8] = {0, 2, 4, 6, 1, 3, 5, 7};

// SADs of the 8 reference descriptors r[0..3] (two per vector, pixel order) against 8
// descriptors given as 4 pairs; result in lane order.
VITRINE_AVX2 __m256i PackSads(__m256i s0, __m256i s1, __m256i s2, __m256i s3) {
  // Each 64-bit lane of a SAD holds one half-sum (< 2^11): pack twice to 16 bits, then add
  // the halves pairwise -> [p0 p2 p4 p6 | p1 p3 p5 p7].
  const __m256i q = _mm256_packs_epi32(_mm256_packs_epi32(s0, s1), _mm256_packs_epi32(s2, s3));
  return _mm256_madd_epi16(q, _mm256_set1_epi16(1));
}

VITRINE_AVX2 __m256i SadBlock(const __m256i* r, const uint8_t* other) {
  const __m256i* o = reinterpret_cast<const __m256i*>(other);
  return PackSads(_mm256_sad_epu8(r[0], _mm256_loadu_si256(o + 0)), _mm256_sad_epu8(r[1], _mm256_loadu_si256(o + 1)),
                  _mm256_sad_epu8(r[2], _mm256_loadu_si256(o + 2)), _mm256_sad_epu8(r[3], _mm256_loadu_si256(o + 3)));
}

VITRINE_AVX2 __m256i LoadPair(const uint8_t* lo, const uint8_t* hi) {
  return _mm256_inserti128_si256(_mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(lo))),
                                 _mm_loadu_si128(reinterpret_cast<const __m128i*>(hi)), 1);
}

// SADs against 8 descriptors at per-pixel addresses q[pixel].
VITRINE_AVX2 __m256i SadScattered(const __m256i* r, const uint8_t* const* q) {
  return PackSads(_mm256_sad_epu8(r[0], LoadPair(q[0], q[1])), _mm256_sad_epu8(r[1], LoadPair(q[2], q[3])),
                  _mm256_sad_epu8(r[2], LoadPair(q[4], q[5])), _mm256_sad_epu8(r[3], LoadPair(q[6], q[7])));
}

// Prior energy per lane for disparities df (float), plane mask applied.
VITRINE_AVX2 __m256i PriorVec(__m256 df, __m256 mu, __m256i plane_mask, __m256 last, const int32_t* table) {
  const __m256 x = _mm256_min_ps(
      _mm256_mul_ps(_mm256_andnot_ps(_mm256_set1_ps(-0.0f), _mm256_sub_ps(df, mu)), _mm256_set1_ps(float(kSub))), last);
  return _mm256_and_si256(_mm256_i32gather_epi32(table, _mm256_cvttps_epi32(x), 4), plane_mask);
}

// PriorVec through the byte tables (same values).
VITRINE_AVX2 __m256i PriorBytes(__m256 df, __m256 mu, __m256i plane_mask, const DenseContext& c) {
  const __m256 x = _mm256_min_ps(
      _mm256_mul_ps(_mm256_andnot_ps(_mm256_set1_ps(-0.0f), _mm256_sub_ps(df, mu)), _mm256_set1_ps(float(kSub))),
      _mm256_set1_ps(64.f));
  const __m256i idx = _mm256_cvttps_epi32(x);  // 0..64
  const __m256i sel = _mm256_srli_epi32(idx, 4);
  __m256i r = _mm256_set1_epi32(c.table[c.table_last]);
  for (int t = 0; t < 4; ++t) {
    const __m256i v = _mm256_shuffle_epi8(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(c.table_bytes[t])), idx);
    r = _mm256_blendv_epi8(r, v, _mm256_cmpeq_epi32(sel, _mm256_set1_epi32(t)));
  }
  return _mm256_and_si256(_mm256_and_si256(r, _mm256_set1_epi32(0xff)), plane_mask);
}

VITRINE_AVX2 __m256i Prior(__m256 df, __m256 mu, __m256i plane_mask, __m256 last, const DenseContext& c) {
  return c.byte_table ? PriorBytes(df, mu, plane_mask, c) : PriorVec(df, mu, plane_mask, last, c.table);
}

// Same selection as DenseRowScalar: each candidate's key is energy << rank_shift | rank
// (rank = its position in the scalar kernel's order), so the smallest key per lane is the
// scalar kernel's first minimum.
VITRINE_AVX2 void DenseGroupAvx2(const DenseContext& c, int v, bool ref_is_left, int u0, int count, int cell) {
  const DenseMatchOptions& o = *c.o;
  const int w = c.ref->width();
  const int dir = ref_is_left ? -1 : 1;
  const __m256i big = _mm256_set1_epi32(std::numeric_limits<int32_t>::max());
  const __m256i lane_px = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
  const __m256i u = _mm256_add_epi32(_mm256_set1_epi32(u0), lane_px);
  const __m256 last = _mm256_set1_ps(static_cast<float>(c.table_last));
  __m256i r[4];
  const uint8_t* ref0 = c.ref->at(u0, v);
  for (int k = 0; k < 4; ++k) r[k] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(ref0) + k);
  // Active lanes: inside the group, textured, some disparity possible.
  __m256i active = _mm256_cmpgt_epi32(_mm256_set1_epi32(count), lane_px);
  {
    const __m256i flat = _mm256_set1_epi8(static_cast<char>(128));
    const __m256i tex = PackSads(_mm256_sad_epu8(r[0], flat), _mm256_sad_epu8(r[1], flat), _mm256_sad_epu8(r[2], flat),
                                 _mm256_sad_epu8(r[3], flat));
    active = _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(o.match_texture), tex), active);
  }
  const __m256i reach = ref_is_left ? u : _mm256_sub_epi32(_mm256_set1_epi32(w - 1), u);
  const __m256i hi_lim = _mm256_min_epi32(_mm256_set1_epi32(o.disp_max), reach);
  active = _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(o.disp_min), hi_lim), active);
  if (_mm256_testz_si256(active, active)) return;
  // Plane prior per lane.
  alignas(32) int32_t tri_px[8] = {-1, -1, -1, -1, -1, -1, -1, -1};
  std::memcpy(tri_px, &c.prior->triangle(v, u0), sizeof(int32_t) * count);  // not past the row's end
  const __m256i tri = _mm256_permutevar8x32_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(tri_px)), lane_px);
  const __m256i plane_mask = _mm256_and_si256(_mm256_cmpgt_epi32(tri, _mm256_set1_epi32(-1)), active);
  const __m256i tri3 = _mm256_mullo_epi32(_mm256_max_epi32(tri, _mm256_setzero_si256()), _mm256_set1_epi32(3));
  // No triangle (no plane) masks every lane off: point the gathers at zeros, not at a null pointer.
  static constexpr float kNoPlane[3] = {0, 0, 0};
  const float* planes =
      c.prior->planes.empty() ? kNoPlane : reinterpret_cast<const float*>(c.prior->planes.data());
  const __m256 fmask = _mm256_castsi256_ps(plane_mask);
  const __m256 pa = _mm256_mask_i32gather_ps(_mm256_setzero_ps(), planes, tri3, fmask, 4);
  const __m256 pb = _mm256_mask_i32gather_ps(_mm256_setzero_ps(), planes + 1, tri3, fmask, 4);
  const __m256 pc = _mm256_mask_i32gather_ps(_mm256_setzero_ps(), planes + 2, tri3, fmask, 4);
  const __m256 mu = _mm256_and_ps(
      _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(pa, _mm256_cvtepi32_ps(u)), _mm256_mul_ps(pb, _mm256_set1_ps(float(v)))), pc),
      fmask);
  // round half away from zero (= RoundPrior): trunc, then the exact fraction decides.
  const __m256 muc = _mm256_min_ps(_mm256_max_ps(mu, _mm256_set1_ps(-1e8f)), _mm256_set1_ps(1e8f));
  const __m256i mt = _mm256_cvttps_epi32(muc);
  const __m256 frac = _mm256_sub_ps(muc, _mm256_cvtepi32_ps(mt));
  const __m256i mround = _mm256_add_epi32(
      _mm256_sub_epi32(mt, _mm256_castps_si256(_mm256_cmp_ps(frac, _mm256_set1_ps(0.5f), _CMP_GE_OQ))),
      _mm256_castps_si256(_mm256_cmp_ps(frac, _mm256_set1_ps(-0.5f), _CMP_LE_OQ)));
  const __m256i radius = _mm256_set1_epi32(o.plane_radius);
  const __m256i lo = _mm256_max_epi32(_mm256_set1_epi32(o.disp_min), _mm256_sub_epi32(mround, radius));
  const __m256i hi = _mm256_min_epi32(hi_lim, _mm256_add_epi32(mround, radius));
  const __m256i window = _mm256_and_si256(plane_mask, _mm256_cmpgt_epi32(_mm256_add_epi32(hi, _mm256_set1_epi32(1)), lo));
  const __m128i shift = _mm_cvtsi32_si128(c.rank_shift);
  const uint8_t* other0 = c.other->at(u0, v);
  __m256i best = big;
  // Plane windows: the union of the lanes' windows.
  if (!_mm256_testz_si256(window, window)) {
    alignas(32) int32_t lo_a[8], hi_a[8], win_a[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(lo_a), lo);
    _mm256_store_si256(reinterpret_cast<__m256i*>(hi_a), hi);
    _mm256_store_si256(reinterpret_cast<__m256i*>(win_a), window);
    int dlo = std::numeric_limits<int>::max(), dhi = std::numeric_limits<int>::min();
    for (int j = 0; j < 8; ++j)
      if (win_a[j]) dlo = std::min(dlo, lo_a[j]), dhi = std::max(dhi, hi_a[j]);
    const __m256i lo1 = _mm256_sub_epi32(lo, _mm256_set1_epi32(1)), hi1 = _mm256_add_epi32(hi, _mm256_set1_epi32(1));
    for (int d = dlo; d <= dhi; ++d) {
      const __m256i dv = _mm256_set1_epi32(d);
      const __m256i e = _mm256_add_epi32(SadBlock(r, other0 + static_cast<ptrdiff_t>(dir * d) * kDescriptorBytes),
                                         Prior(_mm256_set1_ps(float(d)), mu, plane_mask, last, c));
      const __m256i key = _mm256_or_si256(_mm256_sll_epi32(e, shift), _mm256_sub_epi32(dv, lo));
      const __m256i ok = _mm256_and_si256(window, _mm256_and_si256(_mm256_cmpgt_epi32(dv, lo1), _mm256_cmpgt_epi32(hi1, dv)));
      best = _mm256_min_epi32(best, _mm256_blendv_epi8(big, key, ok));
    }
  }
  // Grid candidates of the cell, outside each lane's window.
  const FlatCandidates& fl = *c.flat;
  const int32_t* list = fl.d.data() + fl.first[cell];
  const int n = fl.count[cell];
  {
    alignas(32) int32_t lim_a[8], act_a[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(lim_a), hi_lim);
    _mm256_store_si256(reinterpret_cast<__m256i*>(act_a), active);
    int max_lim = -1;
    for (int j = 0; j < 8; ++j)
      if (act_a[j]) max_lim = std::max(max_lim, lim_a[j]);
    const __m256i lo1 = _mm256_sub_epi32(lo, _mm256_set1_epi32(1)), hi1 = _mm256_add_epi32(hi, _mm256_set1_epi32(1));
    const __m256i lim1 = _mm256_add_epi32(hi_lim, _mm256_set1_epi32(1));
    for (int k = 0; k < n; ++k) {
      const int d = list[k];
      if (d > max_lim) break;  // sorted: nothing acceptable from here on
      const __m256i dv = _mm256_set1_epi32(d);
      const __m256i e = _mm256_add_epi32(SadBlock(r, other0 + static_cast<ptrdiff_t>(dir * d) * kDescriptorBytes),
                                         Prior(_mm256_set1_ps(float(d)), mu, plane_mask, last, c));
      const __m256i key = _mm256_or_si256(_mm256_sll_epi32(e, shift), _mm256_set1_epi32(c.grid_rank0 + k));
      const __m256i in_window = _mm256_and_si256(window, _mm256_and_si256(_mm256_cmpgt_epi32(dv, lo1), _mm256_cmpgt_epi32(hi1, dv)));
      const __m256i ok = _mm256_andnot_si256(in_window, _mm256_and_si256(active, _mm256_cmpgt_epi32(lim1, dv)));
      best = _mm256_min_epi32(best, _mm256_blendv_epi8(big, key, ok));
    }
  }
  const __m256i found = _mm256_cmpgt_epi32(big, best);
  if (_mm256_testz_si256(found, found)) return;
  const __m256i rank = _mm256_and_si256(best, _mm256_set1_epi32((1 << c.rank_shift) - 1));
  const __m256i best_e = _mm256_srl_epi32(best, shift);
  const __m256i is_plane = _mm256_cmpgt_epi32(_mm256_set1_epi32(c.grid_rank0), rank);
  const __m256i from_grid = _mm256_andnot_si256(is_plane, found);
  const __m256i grid_d = _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), list,
                                                     _mm256_and_si256(from_grid, _mm256_sub_epi32(rank, _mm256_set1_epi32(c.grid_rank0))),
                                                     from_grid, 4);
  __m256i best_d = _mm256_blendv_epi8(grid_d, _mm256_add_epi32(lo, rank), is_plane);
  best_d = _mm256_and_si256(best_d, found);
  __m256 result = _mm256_cvtepi32_ps(best_d);
  if (o.subpixel) {
    const __m256i refine = _mm256_and_si256(
        found, _mm256_and_si256(_mm256_cmpgt_epi32(best_d, _mm256_set1_epi32(o.disp_min)), _mm256_cmpgt_epi32(hi_lim, best_d)));
    if (!_mm256_testz_si256(refine, refine)) {
      alignas(32) int32_t bd[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(bd), _mm256_and_si256(best_d, refine));
      __m256i em, ep;
      for (int side = -1; side <= 1; side += 2) {
        const uint8_t* q[8];
        for (int j = 0; j < 8; ++j) {
          // Lanes not refined point at the block's own pixel (harmless; discarded).
          const int dj = bd[j] ? bd[j] + side : 0;
          q[kLanePixel[j]] = other0 + static_cast<ptrdiff_t>(kLanePixel[j] + dir * dj) * kDescriptorBytes;
        }
        const __m256 df = _mm256_cvtepi32_ps(_mm256_add_epi32(best_d, _mm256_set1_epi32(side)));
        const __m256i e = _mm256_add_epi32(SadScattered(r, q), Prior(df, mu, plane_mask, last, c));
        (side < 0 ? em : ep) = e;
      }
      const __m256i denom = _mm256_sub_epi32(_mm256_max_epi32(em, ep), best_e);
      const __m256i ok = _mm256_and_si256(
          refine, _mm256_andnot_si256(_mm256_or_si256(_mm256_cmpgt_epi32(best_e, em), _mm256_cmpgt_epi32(best_e, ep)),
                                      _mm256_cmpgt_epi32(denom, _mm256_setzero_si256())));
      const __m256 delta = _mm256_div_ps(_mm256_mul_ps(_mm256_set1_ps(0.5f), _mm256_cvtepi32_ps(_mm256_sub_epi32(em, ep))),
                                         _mm256_cvtepi32_ps(_mm256_max_epi32(denom, _mm256_set1_epi32(1))));
      result = _mm256_blendv_ps(result, _mm256_add_ps(result, delta), _mm256_castsi256_ps(ok));
    }
  }
  // Back to pixel order; store the found lanes only.
  const __m256i to_pixel = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
  const __m256 out = _mm256_permutevar8x32_ps(result, to_pixel);
  const __m256i store = _mm256_permutevar8x32_epi32(found, to_pixel);
  _mm256_maskstore_ps(&(*c.out)(v, u0), store, out);
}

VITRINE_AVX2 void DenseRowAvx2(const DenseContext& c, int v, bool ref_is_left) {
  const int w = c.ref->width(), cs = c.grid->cell_size;
  const int cell_row = (v / cs) * c.grid->cols;
  for (int cu = 0; cu < w; cu += cs) {
    const int end = std::min(w, cu + cs);
    for (int u0 = cu; u0 < end; u0 += 8) DenseGroupAvx2(c, v, ref_is_left, u0, std::min(8, end - u0), cell_row + cu / cs);
  }
}
#undef VITRINE_AVX2
#endif

}  // namespace

cv::Mat1f DenseMatch(const DescriptorImage& ref, const DescriptorImage& other, bool ref_is_left, const PlanePrior& prior,
                     const CandidateGrid& grid, const DenseMatchOptions& o, int threads) {
  cv::Mat1f out;
  DenseMatch(ref, other, ref_is_left, prior, grid, o, out, threads);
  return out;
}

void DenseMatch(const DescriptorImage& ref, const DescriptorImage& other, bool ref_is_left, const PlanePrior& prior,
                const CandidateGrid& grid, const DenseMatchOptions& o, cv::Mat1f& out, int threads) {
  o.Check();
  const int w = ref.width(), h = ref.height();
  if (other.width() != w || other.height() != h) throw InputError("dense matching", "descriptor images differ in size");
  if (prior.triangle.rows != h || prior.triangle.cols != w) throw InputError("dense matching", "prior has a wrong size");
  if (o.disp_max > 1023) throw InputError("dense matching", "disp_max must be <= 1023");
  // Prior energy in SAD units, tabulated at 1/16 px of |d - mu|; the last entry is the
  // prior far from the plane.
  const int table_size = kSub * (o.plane_radius + 8) + 1;
  std::vector<int32_t> table(table_size);
  const double norm = std::log(o.gamma + 1.0);
  for (int i = 0; i < table_size - 1; ++i) {
    const double x = double(i) / kSub;
    table[i] = static_cast<int32_t>(std::lround((norm - std::log(o.gamma + std::exp(-x * x / (2 * o.sigma * o.sigma)))) / o.beta));
  }
  table[table_size - 1] = static_cast<int32_t>(std::lround((norm - std::log(o.gamma)) / o.beta));
  out.create(h, w);
  out.setTo(std::numeric_limits<float>::infinity());

  DenseContext c{&ref, &other, &prior, &grid, nullptr, &o, table.data(), table_size - 1, 0, 0, &out};
  // Vector kernel: keys must fit in 31 bits (energy < 4081 + max prior).
  size_t max_list = 0;
  for (const auto& cell : grid.cells) max_list = std::max(max_list, cell.size());
  c.grid_rank0 = 2 * o.plane_radius + 1;  // plane window ranks come first
  const long long max_rank = c.grid_rank0 + static_cast<long long>(max_list) + 8;
  while ((1LL << c.rank_shift) <= max_rank) ++c.rank_shift;
  const long long max_energy = 4080LL + *std::max_element(table.begin(), table.end());
  bool vector = ActiveSimdLevel() == SimdLevel::kAvx2 && (max_energy << c.rank_shift) < (1LL << 31) - 1 &&
                table_size < (1 << 20);
  {
    int saturated = table_size - 1;  // first index from which the table holds the far value
    while (saturated > 0 && table[saturated - 1] == table[table_size - 1]) --saturated;
    bool bytes = saturated <= 64;
    for (int i = 0; i < std::min(64, table_size); ++i) bytes = bytes && table[i] >= 0 && table[i] <= 255;
    bytes = bytes && table[table_size - 1] >= 0 && table[table_size - 1] <= 255;
    c.byte_table = bytes;
    for (int t = 0; t < 4 && bytes; ++t)
      for (int j = 0; j < 16; ++j) {
        const int i = std::min(16 * t + j, table_size - 1);
        c.table_bytes[t][j] = c.table_bytes[t][16 + j] = static_cast<uint8_t>(table[i]);
      }
  }
  FlatCandidates flat;
  if (vector) {
    flat = Flatten(grid);
    c.flat = &flat;
  }
#ifndef __x86_64__
  vector = false;
#endif
  const bool sse = ActiveSimdLevel() != SimdLevel::kScalar;
  ParallelFor(h, threads, [&](int begin, int end) {
    for (int v = begin; v < end; ++v) {
#ifdef __x86_64__
      if (vector) {
        DenseRowAvx2(c, v, ref_is_left);
        continue;
      }
#endif
      if (sse) DenseRowScalar<true>(c, v, ref_is_left);
      else DenseRowScalar<false>(c, v, ref_is_left);
    }
  }, 4);
}

}  // namespace vitrine::stereo
