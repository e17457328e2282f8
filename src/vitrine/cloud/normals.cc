#include "vitrine/cloud/normals.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define VITRINE_CLOUD_X86 1
#endif

#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {

void NormalOptions::Check() const {
  ProblemList problems("normal estimation options");
  problems.Require(radius > 0 && std::isfinite(radius), "radius must be > 0");
  problems.Require(max_neighbours >= 3, "max_neighbours must be >= 3");
  problems.ThrowIfAny();
}

namespace {

// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix in closed
// form: D. Eberly, "A Robust Eigensolver for 3x3 Symmetric Matrices" (Geometric
// Tools, 2014), the method and the branch order of Open3D 0.16's FastEigen3x3, so
// that the normals (signs included) come out as Open3D's. Zero for the zero matrix.
Eigen::Vector3d EigenvectorOfEigenvalue(const Eigen::Matrix3d& A, double eval) {
  const Eigen::Vector3d r0(A(0, 0) - eval, A(0, 1), A(0, 2));
  const Eigen::Vector3d r1(A(0, 1), A(1, 1) - eval, A(1, 2));
  const Eigen::Vector3d r2(A(0, 2), A(1, 2), A(2, 2) - eval);
  const Eigen::Vector3d c01 = r0.cross(r1), c02 = r0.cross(r2), c12 = r1.cross(r2);
  const double d0 = c01.dot(c01), d1 = c02.dot(c02), d2 = c12.dot(c12);
  // The most stable of the three cross products (largest) spans the null space.
  if (d1 > d0 && !(d2 > d1)) return c02 / std::sqrt(d1);
  if (d2 > d0 && d2 > d1) return c12 / std::sqrt(d2);
  return c01 / std::sqrt(d0);
}

// Eigenvector of eigenvalue `eval` orthogonal to the known eigenvector `e0`: the
// 2x2 problem in the plane orthogonal to e0.
Eigen::Vector3d EigenvectorInPlane(const Eigen::Matrix3d& A, const Eigen::Vector3d& e0, double eval) {
  Eigen::Vector3d U;
  if (std::abs(e0.x()) > std::abs(e0.y())) {
    const double inv = 1 / std::sqrt(e0.x() * e0.x() + e0.z() * e0.z());
    U = Eigen::Vector3d(-e0.z() * inv, 0, e0.x() * inv);
  } else {
    const double inv = 1 / std::sqrt(e0.y() * e0.y() + e0.z() * e0.z());
    U = Eigen::Vector3d(0, e0.z() * inv, -e0.y() * inv);
  }
  const Eigen::Vector3d V = e0.cross(U);
  const Eigen::Vector3d AU(A(0, 0) * U(0) + A(0, 1) * U(1) + A(0, 2) * U(2), A(0, 1) * U(0) + A(1, 1) * U(1) + A(1, 2) * U(2),
                           A(0, 2) * U(0) + A(1, 2) * U(1) + A(2, 2) * U(2));
  const Eigen::Vector3d AV(A(0, 0) * V(0) + A(0, 1) * V(1) + A(0, 2) * V(2), A(0, 1) * V(0) + A(1, 1) * V(1) + A(1, 2) * V(2),
                           A(0, 2) * V(0) + A(1, 2) * V(1) + A(2, 2) * V(2));
  double m00 = U(0) * AU(0) + U(1) * AU(1) + U(2) * AU(2) - eval;
  double m01 = U(0) * AV(0) + U(1) * AV(1) + U(2) * AV(2);
  double m11 = V(0) * AV(0) + V(1) * AV(1) + V(2) * AV(2) - eval;
  const double a00 = std::abs(m00), a01 = std::abs(m01), a11 = std::abs(m11);
  // (p, q) scaled to a unit vector, dividing by the larger of the two first.
  auto unit = [](double& p, double& q) {
    if (std::abs(p) >= std::abs(q)) {
      q /= p;
      p = 1 / std::sqrt(1 + q * q);
      q *= p;
    } else {
      p /= q;
      q = 1 / std::sqrt(1 + p * p);
      p *= q;
    }
  };
  if (a00 >= a11) {
    if (std::max(a00, a01) <= 0) return U;
    unit(m00, m01);
    return m01 * U - m00 * V;
  }
  if (std::max(a11, a01) <= 0) return U;
  unit(m11, m01);
  return m11 * U - m01 * V;
}

Eigen::Vector3d SmallestEigenvector(const Eigen::Matrix3d& covariance) {
  const double scale = covariance.maxCoeff();  // as Open3D: the largest entry, not |entry|
  if (scale == 0) return Eigen::Vector3d::Zero();
  const Eigen::Matrix3d A = covariance / scale;
  const double off = A(0, 1) * A(0, 1) + A(0, 2) * A(0, 2) + A(1, 2) * A(1, 2);
  if (!(off > 0)) {  // diagonal: the axis of the smallest entry
    if (A(0, 0) < A(1, 1) && A(0, 0) < A(2, 2)) return {1, 0, 0};
    if (A(1, 1) < A(0, 0) && A(1, 1) < A(2, 2)) return {0, 1, 0};
    return {0, 0, 1};
  }
  const double q = (A(0, 0) + A(1, 1) + A(2, 2)) / 3;
  const double b00 = A(0, 0) - q, b11 = A(1, 1) - q, b22 = A(2, 2) - q;
  const double p = std::sqrt((b00 * b00 + b11 * b11 + b22 * b22 + off * 2) / 6);
  const double c00 = b11 * b22 - A(1, 2) * A(1, 2);
  const double c01 = A(0, 1) * b22 - A(1, 2) * A(0, 2);
  const double c02 = A(0, 1) * A(1, 2) - b11 * A(0, 2);
  const double half_det = std::clamp((b00 * c00 - A(0, 1) * c01 + A(0, 2) * c02) / (p * p * p) * 0.5, -1.0, 1.0);
  const double angle = std::acos(half_det) / 3;
  // cos(angle + 2 pi / 3) from cos and sin of angle (in [0, pi / 3], so sin >= 0): one libm call less.
  constexpr double kSqrt3 = 1.73205080756887729;
  const double ca = std::cos(angle), sa = std::sqrt(std::max(0.0, 1 - ca * ca));
  const double beta2 = ca * 2, beta0 = -ca - kSqrt3 * sa, beta1 = -(beta0 + beta2);
  const double e0 = q + p * beta0, e1 = q + p * beta1, e2 = q + p * beta2;
  // Start from the eigenvalue farthest from the other two (best conditioned).
  if (half_det >= 0) {
    const Eigen::Vector3d v2 = EigenvectorOfEigenvalue(A, e2);
    if (e2 < e0 && e2 < e1) return v2;
    const Eigen::Vector3d v1 = EigenvectorInPlane(A, v2, e1);
    if (e1 < e0 && e1 < e2) return v1;
    return v1.cross(v2);
  }
  const Eigen::Vector3d v0 = EigenvectorOfEigenvalue(A, e0);
  if (e0 < e1 && e0 < e2) return v0;
  const Eigen::Vector3d v1 = EigenvectorInPlane(A, v0, e1);
  if (e1 < e0 && e1 < e2) return v1;
  return v0.cross(v1);
}

}  // namespace

namespace {

// The normal search's candidates of one run of points, copied out of the grid into
// contiguous arrays: the kernels below then run over one long array instead of many short
// column runs. Eight NaN slots follow the last candidate, so whole vectors can be read: their
// distances are NaN, which no bound selects (an +inf padding would be selected by an +inf
// bound, as a radius beyond sqrt(FLT_MAX) gives, and overrun the compacted arrays).
struct Candidates {
  std::vector<float> x, y, z;
  std::vector<std::uint32_t> id;  // the point's index in the grid's order
  std::size_t size = 0;

  template <typename RangeT>
  void Gather(const float* X, const float* Y, const float* Z, const std::vector<RangeT>& ranges) {
    size = 0;
    for (const auto& r : ranges) size += r.end - r.begin;
    constexpr float kPad = std::numeric_limits<float>::quiet_NaN();
    x.resize(size + 8);
    y.resize(size + 8);
    z.resize(size + 8);
    id.resize(size + 8);
    std::size_t t = 0;
    for (const auto& r : ranges) {
      const std::size_t n = r.end - r.begin;
      std::copy_n(X + r.begin, n, x.begin() + static_cast<std::ptrdiff_t>(t));
      std::copy_n(Y + r.begin, n, y.begin() + static_cast<std::ptrdiff_t>(t));
      std::copy_n(Z + r.begin, n, z.begin() + static_cast<std::ptrdiff_t>(t));
      std::uint32_t* dst = id.data() + t;
      for (std::uint32_t j = 0; j < n; ++j) dst[j] = r.begin + j;
      t += n;
    }
    std::fill_n(x.begin() + static_cast<std::ptrdiff_t>(size), 8, kPad);
    std::fill_n(y.begin() + static_cast<std::ptrdiff_t>(size), 8, kPad);
    std::fill_n(z.begin() + static_cast<std::ptrdiff_t>(size), 8, kPad);
    std::fill_n(id.begin() + static_cast<std::ptrdiff_t>(size), 8, 0u);
  }
};

// The squared float distance of every candidate to p goes to d2 (size + 8 slots), and
// within[b] counts those <= bound[b].
constexpr int kLadderSteps = 6;

void LadderDistancesScalar(const Candidates& c, float px, float py, float pz, const float* bound, float* d2,
                           std::uint32_t* within) {
  static_assert(kLadderSteps == 6);
  // Locals: an array would round-trip through memory per candidate.
  std::uint32_t w0 = 0, w1 = 0, w2 = 0, w3 = 0, w4 = 0, w5 = 0;
  for (std::size_t t = 0; t < c.size; ++t) {
    const float dx = c.x[t] - px, dy = c.y[t] - py, dz = c.z[t] - pz;
    const float e = dx * dx + dy * dy + dz * dz;
    d2[t] = e;
    w0 += e <= bound[0];
    w1 += e <= bound[1];
    w2 += e <= bound[2];
    w3 += e <= bound[3];
    w4 += e <= bound[4];
    w5 += e <= bound[5];
  }
  within[0] = w0, within[1] = w1, within[2] = w2, within[3] = w3, within[4] = w4, within[5] = w5;
}

#ifdef VITRINE_CLOUD_X86
// No FMA on purpose: the same rounding as the scalar kernel, so both pick the same candidates.
// The NaN padding counts nowhere.
__attribute__((target("avx2"))) void LadderDistancesAvx2(const Candidates& c, float px, float py, float pz, const float* bound,
                                                        float* d2, std::uint32_t* within) {
  static_assert(kLadderSteps == 6);
  const __m256 vx = _mm256_set1_ps(px), vy = _mm256_set1_ps(py), vz = _mm256_set1_ps(pz);
  // Named locals, not arrays: the bounds stay in registers (or fold into the compares)
  // instead of being reloaded around the d2 stores, which may alias them.
  const __m256 b0 = _mm256_set1_ps(bound[0]), b1 = _mm256_set1_ps(bound[1]), b2 = _mm256_set1_ps(bound[2]),
               b3 = _mm256_set1_ps(bound[3]), b4 = _mm256_set1_ps(bound[4]), b5 = _mm256_set1_ps(bound[5]);
  __m256i c0 = _mm256_setzero_si256(), c1 = c0, c2 = c0, c3 = c0, c4 = c0, c5 = c0;  // minus the counts
  const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data();
  const std::size_t n = c.size;
  for (std::size_t t = 0; t < n; t += 8) {
    const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(X + t), vx);
    const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(Y + t), vy);
    const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(Z + t), vz);
    const __m256 e = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    _mm256_storeu_ps(d2 + t, e);
    c0 = _mm256_add_epi32(c0, _mm256_castps_si256(_mm256_cmp_ps(e, b0, _CMP_LE_OQ)));
    c1 = _mm256_add_epi32(c1, _mm256_castps_si256(_mm256_cmp_ps(e, b1, _CMP_LE_OQ)));
    c2 = _mm256_add_epi32(c2, _mm256_castps_si256(_mm256_cmp_ps(e, b2, _CMP_LE_OQ)));
    c3 = _mm256_add_epi32(c3, _mm256_castps_si256(_mm256_cmp_ps(e, b3, _CMP_LE_OQ)));
    c4 = _mm256_add_epi32(c4, _mm256_castps_si256(_mm256_cmp_ps(e, b4, _CMP_LE_OQ)));
    c5 = _mm256_add_epi32(c5, _mm256_castps_si256(_mm256_cmp_ps(e, b5, _CMP_LE_OQ)));
  }
  // Lane sums of the six counts: hadd trees, then the two halves added.
  const __m256i h0 = _mm256_hadd_epi32(_mm256_hadd_epi32(c0, c1), _mm256_hadd_epi32(c2, c3));
  const __m256i h1 = _mm256_hadd_epi32(_mm256_hadd_epi32(c4, c5), _mm256_setzero_si256());
  const __m128i s0 = _mm_sub_epi32(_mm_setzero_si128(), _mm_add_epi32(_mm256_castsi256_si128(h0), _mm256_extracti128_si256(h0, 1)));
  const __m128i s1 = _mm_sub_epi32(_mm_setzero_si128(), _mm_add_epi32(_mm256_castsi256_si128(h1), _mm256_extracti128_si256(h1, 1)));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(within), s0);
  within[4] = static_cast<std::uint32_t>(_mm_cvtsi128_si32(s1));
  within[5] = static_cast<std::uint32_t>(_mm_extract_epi32(s1, 1));
}

// For each 8-bit mask, the positions of its set bits packed to the front (one byte each).
const std::array<std::uint64_t, 256>& CompressTable() {
  static const std::array<std::uint64_t, 256> table = [] {
    std::array<std::uint64_t, 256> t{};
    for (int m = 0; m < 256; ++m) {
      int k = 0;
      for (int b = 0; b < 8; ++b) {
        if (m & (1 << b)) t[m] |= static_cast<std::uint64_t>(b) << (8 * k++);
      }
    }
    return t;
  }();
  return table;
}

#endif

// The candidates with d2 <= keep, compacted (coordinates and ids) into s*, in order; the
// outputs need 8 spare slots.
struct Selected {
  std::vector<float> x, y, z;
  std::vector<std::uint32_t> id;
  void Reserve(std::size_t n) {
    if (x.size() < n) {
      x.resize(n);
      y.resize(n);
      z.resize(n);
      id.resize(n);
    }
  }
};

std::size_t SelectCompactScalar(const Candidates& c, const float* d2, float keep, Selected& s) {
  std::size_t kept = 0;
  float *sx = s.x.data(), *sy = s.y.data(), *sz = s.z.data();
  std::uint32_t* sid = s.id.data();
  for (std::size_t t = 0; t < c.size; ++t) {  // branch-free compaction
    sx[kept] = c.x[t];
    sy[kept] = c.y[t];
    sz[kept] = c.z[t];
    sid[kept] = c.id[t];
    kept += d2[t] <= keep;
  }
  return kept;
}

// Keys ((float bits of the double d^2) << 32 | id) of the selected candidates with
// d^2 < r2, split at sure_below into near and band (each needs kept + 4 slots).
void KeysScalar(const Selected& s, std::size_t kept, float px, float py, float pz, double r2, std::uint64_t sure_below,
                std::uint64_t* near, std::uint64_t* band, std::size_t& n_near_out, std::size_t& n_band_out) {
  std::size_t n_near = 0, n_band = 0;
  for (std::size_t t = 0; t < kept; ++t) {
    // Open3D's distance: double differences of the float coordinates, summed x, y, z;
    // it keeps the nearest max_nn with d^2 < r^2.
    const double ex = static_cast<double>(s.x[t]) - px, ey = static_cast<double>(s.y[t]) - py,
                 ez = static_cast<double>(s.z[t]) - pz;
    const double e2 = ex * ex + ey * ey + ez * ez;
    const std::uint64_t key = (static_cast<std::uint64_t>(std::bit_cast<std::uint32_t>(static_cast<float>(e2))) << 32) | s.id[t];
    const bool in = e2 < r2, sure = key < sure_below;
    near[n_near] = key;
    band[n_band] = key;
    n_near += in && sure;
    n_band += in && !sure;
  }
  n_near_out = n_near;
  n_band_out = n_band;
}

// Raw moments (sum x, y, z, xx, xy, xz, yy, yz, zz) of the points keys[0, n) index, summed
// in four interleaved lanes (t % 4) reduced as (l0 + l1) + (l2 + l3): the AVX2 kernel's order.
// Returns the largest key's high half.
std::uint32_t MomentsScalar(const std::uint64_t* keys, std::size_t n, const float* X, const float* Y, const float* Z, double* m) {
  double acc[9][4] = {};
  std::uint32_t hi = 0;
  for (std::size_t t = 0; t < n; ++t) {
    const std::uint64_t e = keys[t];
    const auto j = static_cast<std::uint32_t>(e);
    hi = std::max(hi, static_cast<std::uint32_t>(e >> 32));
    const double x = X[j], y = Y[j], z = Z[j];
    const std::size_t l = t & 3;
    acc[0][l] += x;
    acc[1][l] += y;
    acc[2][l] += z;
    acc[3][l] += x * x;
    acc[4][l] += x * y;
    acc[5][l] += x * z;
    acc[6][l] += y * y;
    acc[7][l] += y * z;
    acc[8][l] += z * z;
  }
  for (int i = 0; i < 9; ++i) m[i] = (acc[i][0] + acc[i][1]) + (acc[i][2] + acc[i][3]);
  return hi;
}

#ifdef VITRINE_CLOUD_X86
__attribute__((target("avx2"))) std::size_t SelectCompactAvx2(const Candidates& c, const float* d2, float keep, Selected& s) {
  const auto& table = CompressTable();
  const __m256 vk = _mm256_set1_ps(keep);
  float *sx = s.x.data(), *sy = s.y.data(), *sz = s.z.data();
  std::uint32_t* sid = s.id.data();
  const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data();
  const std::uint32_t* I = c.id.data();
  std::size_t kept = 0;
  for (std::size_t t = 0; t < c.size; t += 8) {
    const int mask = _mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(d2 + t), vk, _CMP_LE_OQ));
    const __m256i pos = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(table[mask])));
    _mm256_storeu_ps(sx + kept, _mm256_permutevar8x32_ps(_mm256_loadu_ps(X + t), pos));
    _mm256_storeu_ps(sy + kept, _mm256_permutevar8x32_ps(_mm256_loadu_ps(Y + t), pos));
    _mm256_storeu_ps(sz + kept, _mm256_permutevar8x32_ps(_mm256_loadu_ps(Z + t), pos));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(sid + kept),
                        _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(I + t)), pos));
    kept += static_cast<std::size_t>(std::popcount(static_cast<unsigned>(mask)));
  }
  return kept;
}

// For each 4-bit mask of 64-bit lanes, the 32-bit lane permutation packing them to the front.
const std::array<std::array<std::int32_t, 8>, 16>& Compress64Table() {
  static const std::array<std::array<std::int32_t, 8>, 16> table = [] {
    std::array<std::array<std::int32_t, 8>, 16> t{};
    for (int m = 0; m < 16; ++m) {
      int k = 0;
      for (int b = 0; b < 4; ++b) {
        if (m & (1 << b)) {
          t[m][2 * k] = 2 * b;
          t[m][2 * k + 1] = 2 * b + 1;
          ++k;
        }
      }
    }
    return t;
  }();
  return table;
}

__attribute__((target("avx2"))) void KeysAvx2(const Selected& s, std::size_t kept, float px, float py, float pz, double r2,
                                              std::uint64_t sure_below, std::uint64_t* near, std::uint64_t* band,
                                              std::size_t& n_near_out, std::size_t& n_band_out) {
  const auto& table = Compress64Table();
  const __m256d vx = _mm256_set1_pd(px), vy = _mm256_set1_pd(py), vz = _mm256_set1_pd(pz), vr2 = _mm256_set1_pd(r2);
  // Keys are below 2^63 (non-negative float bits), so the signed compare orders them.
  const __m256i vsure = _mm256_set1_epi64x(static_cast<long long>(sure_below));
  std::size_t n_near = 0, n_band = 0;
  for (std::size_t t = 0; t < kept; t += 4) {
    const __m256d ex = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(s.x.data() + t)), vx);
    const __m256d ey = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(s.y.data() + t)), vy);
    const __m256d ez = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(s.z.data() + t)), vz);
    const __m256d e2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(ex, ex), _mm256_mul_pd(ey, ey)), _mm256_mul_pd(ez, ez));
    const __m256i f = _mm256_cvtepu32_epi64(_mm_castps_si128(_mm256_cvtpd_ps(e2)));
    const __m256i id = _mm256_cvtepu32_epi64(_mm_loadu_si128(reinterpret_cast<const __m128i*>(s.id.data() + t)));
    const __m256i key = _mm256_or_si256(_mm256_slli_epi64(f, 32), id);
    const __m256i in = _mm256_castpd_si256(_mm256_cmp_pd(e2, vr2, _CMP_LT_OQ));  // NaN padding: never in
    const __m256i sure = _mm256_cmpgt_epi64(vsure, key);
    const int mn = _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_and_si256(in, sure)));
    const int mb = _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_andnot_si256(sure, in)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(near + n_near),
                        _mm256_permutevar8x32_epi32(key, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(table[mn].data()))));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(band + n_band),
                        _mm256_permutevar8x32_epi32(key, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(table[mb].data()))));
    n_near += static_cast<std::size_t>(std::popcount(static_cast<unsigned>(mn)));
    n_band += static_cast<std::size_t>(std::popcount(static_cast<unsigned>(mb)));
  }
  n_near_out = n_near;
  n_band_out = n_band;
}

// (l0 + l1) + (l2 + l3) of a and b, as the two lanes of one vector.
__attribute__((target("avx2"), always_inline)) inline __m128d Reduce2(__m256d a, __m256d b) {
  const __m256d h = _mm256_hadd_pd(a, b);  // (a0 + a1, b0 + b1, a2 + a3, b2 + b3)
  return _mm_add_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd(h, 1));
}

// keys[n, n + 4) must index a zero point (the grid's sentinel) with a zero high half.
__attribute__((target("avx2"))) std::uint32_t MomentsAvx2(const std::uint64_t* keys, std::size_t n, const float* X, const float* Y,
                                                          const float* Z, double* m) {
  __m256d sx = _mm256_setzero_pd(), sy = sx, sz = sx, sxx = sx, sxy = sx, sxz = sx, syy = sx, syz = sx, szz = sx;
  __m256i hi = _mm256_setzero_si256();
  const __m256i low = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
  for (std::size_t t = 0; t < n; t += 4) {
    const __m256i key = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(keys + t));
    hi = _mm256_max_epu32(hi, key);  // odd lanes: the high halves
    const __m128i idx = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(key, low));
    const __m256d x = _mm256_cvtps_pd(_mm_i32gather_ps(X, idx, 4));
    const __m256d y = _mm256_cvtps_pd(_mm_i32gather_ps(Y, idx, 4));
    const __m256d z = _mm256_cvtps_pd(_mm_i32gather_ps(Z, idx, 4));
    sx = _mm256_add_pd(sx, x);
    sy = _mm256_add_pd(sy, y);
    sz = _mm256_add_pd(sz, z);
    sxx = _mm256_add_pd(sxx, _mm256_mul_pd(x, x));
    sxy = _mm256_add_pd(sxy, _mm256_mul_pd(x, y));
    sxz = _mm256_add_pd(sxz, _mm256_mul_pd(x, z));
    syy = _mm256_add_pd(syy, _mm256_mul_pd(y, y));
    syz = _mm256_add_pd(syz, _mm256_mul_pd(y, z));
    szz = _mm256_add_pd(szz, _mm256_mul_pd(z, z));
  }
  _mm_storeu_pd(m + 0, Reduce2(sx, sy));
  _mm_storeu_pd(m + 2, Reduce2(sz, sxx));
  _mm_storeu_pd(m + 4, Reduce2(sxy, sxz));
  _mm_storeu_pd(m + 6, Reduce2(syy, syz));
  const __m128d zz = Reduce2(szz, szz);
  _mm_storel_pd(m + 8, zz);
  const __m128i h = _mm_max_epu32(_mm256_castsi256_si128(hi), _mm256_extracti128_si256(hi, 1));
  return std::max(static_cast<std::uint32_t>(_mm_extract_epi32(h, 1)), static_cast<std::uint32_t>(_mm_extract_epi32(h, 3)));
}
#endif

// Moves the k smallest of keys[0, n) to the front; returns min(n, k). The ladder leaves
// only a few too many: dropping the largest one by one beats nth_element's unpredictable
// branches at these sizes.
std::size_t KeepNearest(std::uint64_t* keys, std::size_t n, std::size_t k) {
  if (n <= k) return n;
  if (n - k > 12) {
    std::nth_element(keys, keys + (k - 1), keys + n);
    return k;
  }
  while (n > k) {
    std::size_t far = 0;
    std::uint64_t farthest = keys[0];  // in a register: no load on the dependency chain
    for (std::size_t t = 1; t < n; ++t) {
      const bool beyond = keys[t] > farthest;
      farthest = beyond ? keys[t] : farthest;
      far = beyond ? t : far;
    }
    keys[far] = keys[--n];
  }
  return n;
}

bool UseAvx2Kernels() {
#ifdef VITRINE_CLOUD_X86
  static const bool use = std::getenv("VITRINE_NO_AVX2") == nullptr && __builtin_cpu_supports("avx2");
  return use;
#else
  return false;
#endif
}


// Points bucketed into vertical columns (square cells of edge `cell` in x, y), each
// column sorted by z, copied into contiguous float arrays. Any box's neighbourhood
// is then a few contiguous runs, one per nearby column, found with one hash lookup
// and a binary search in z: a reach-2 neighbourhood costs 25 lookups instead of the
// 125 of a cubic grid, and the z extent is cut exactly rather than to whole cells.
class ColumnGrid {
 public:
  struct Range {
    std::uint32_t begin, end;
  };

  ColumnGrid(const std::vector<Eigen::Vector3f>& points, double cell, int threads)
      : cell_(cell), inv_cell_(1.0 / cell), columns_(std::max<std::size_t>(1024, points.size() / 16)) {
    const std::size_t n = points.size();
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    for (const auto& p : points) lo = lo.cwiseMin(p);
    ox_ = lo.x();
    oy_ = lo.y();
    std::vector<std::uint64_t> keys(n);
    for (std::size_t i = 0; i < n; ++i) {
      // In double, before any integer conversion: a tiny cell or a huge extent gives quotients
      // far beyond int range (or inf), whose conversion would be undefined.
      const double cx = std::floor((static_cast<double>(points[i].x()) - ox_) * inv_cell_);
      const double cy = std::floor((static_cast<double>(points[i].y()) - oy_) * inv_cell_);
      if (!(cx < kMaxCellIndex && cy < kMaxCellIndex)) {
        throw InputError("point cloud", fmt::format("its x/y extent spans more than {} search cells of {:.3g} (half the "
                                                    "normal radius): the radius is too small for the cloud's extent",
                                                    kMaxCellIndex, cell));
      }
      keys[i] = ColumnKey(static_cast<int>(cx), static_cast<int>(cy));
    }
    CellBins bins = BinByCell(keys, columns_);
    start_ = std::move(bins.start);
    id_ = std::move(bins.order);
    for (const std::uint64_t key : bins.keys) {
      col_x_.push_back(static_cast<int>(key >> 32));
      col_y_.push_back(static_cast<int>(static_cast<std::uint32_t>(key)));
    }
    x_.resize(n + 1);  // [n]: a zero point, the kernels' padding
    y_.resize(n + 1);
    z_.resize(n + 1);
    ParallelFor(static_cast<int>(col_x_.size()), threads, [&](int begin, int end) {
      for (int c = begin; c < end; ++c) {
        // z order, ties by index: deterministic.
        std::sort(id_.begin() + start_[c], id_.begin() + start_[c + 1], [&](std::uint32_t a, std::uint32_t b) {
          return points[a].z() < points[b].z() || (points[a].z() == points[b].z() && a < b);
        });
        for (std::uint32_t k = start_[c]; k < start_[c + 1]; ++k) {
          x_[k] = points[id_[k]].x();
          y_[k] = points[id_[k]].y();
          z_[k] = points[id_[k]].z();
        }
      }
    }, 64);
  }

  std::size_t column_count() const { return col_x_.size(); }
  std::uint32_t ColumnBegin(std::size_t c) const { return start_[c]; }
  std::uint32_t ColumnEnd(std::size_t c) const { return start_[c + 1]; }
  const float* x() const { return x_.data(); }
  const float* y() const { return y_.data(); }
  const float* z() const { return z_.data(); }
  // Original index of sorted point k.
  std::uint32_t id(std::uint32_t k) const { return id_[k]; }
  // Index of the zero point after the last.
  std::uint32_t sentinel() const { return static_cast<std::uint32_t>(x_.size() - 1); }

  // Appends the runs of points within the box [lo, hi] dilated by `radius` (a superset:
  // whole columns in x, y, exact in z).
  // A nearby column and the run of its points last found near a query.
  struct ColumnCursor {
    std::uint32_t column, begin, end;
  };

  // The columns that can hold points within `radius` of column `col`'s cell: the hash
  // lookups a column's runs would otherwise repeat.
  void ColumnsNear(std::size_t col, double radius, std::vector<ColumnCursor>& out) const {
    out.clear();
    const int reach = static_cast<int>(std::ceil(radius * inv_cell_));
    for (int cx = std::max(col_x_[col] - reach, 0); cx <= col_x_[col] + reach; ++cx) {
      for (int cy = std::max(col_y_[col] - reach, 0); cy <= col_y_[col] + reach; ++cy) {
        if (cx >= kMaxCellIndex || cy >= kMaxCellIndex) continue;
        const std::uint32_t c = columns_.Find(ColumnKey(cx, cy));
        if (c != CellMap::kNone) out.push_back({c, start_[c], start_[c]});
      }
    }
  }

  // Runs of the points of `columns` (from ColumnsNear with at least `radius`) that can lie
  // within `radius` of the box [lo, hi] inside the column's cell. Successive queries of one
  // column's runs move up in z, so each cursor steps from where it was instead of searching.
  void RangesNear(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, double radius, std::vector<ColumnCursor>& columns,
                  std::vector<Range>& out) const {
    out.clear();
    const double r2 = radius * radius;
    const float zlo = lo.z() - static_cast<float>(radius), zhi = hi.z() + static_cast<float>(radius);
    // Squared gap between [a, b] and the column slab [i, i + 1) * cell along one axis.
    auto gap2 = [&](double a, double b, double origin, int i) {
      const double s0 = origin + static_cast<double>(i) * cell_, s1 = s0 + cell_;
      const double g = a > s1 ? a - s1 : (b < s0 ? s0 - b : 0.0);
      return g * g;
    };
    const float* z = z_.data();
    for (ColumnCursor& cur : columns) {
      const std::uint32_t c = cur.column;
      if (gap2(lo.x(), hi.x(), ox_, col_x_[c]) + gap2(lo.y(), hi.y(), oy_, col_y_[c]) > r2) continue;
      const std::uint32_t first = start_[c], last = start_[c + 1];
      std::uint32_t b = cur.begin, e = std::max(cur.end, b);
      while (b < last && z[b] < zlo) ++b;  // first z >= zlo
      while (b > first && z[b - 1] >= zlo) --b;
      e = std::max(e, b);
      while (e < last && z[e] <= zhi) ++e;  // first z > zhi
      while (e > b && z[e - 1] > zhi) --e;
      cur.begin = b;
      cur.end = e;
      if (b < e) out.push_back({b, e});
    }
  }

 private:
  static std::uint64_t ColumnKey(int cx, int cy) { return (static_cast<std::uint64_t>(cx) << 32) | static_cast<std::uint32_t>(cy); }

  double cell_, inv_cell_;
  double ox_ = 0, oy_ = 0;
  CellMap columns_;
  std::vector<int> col_x_, col_y_;
  std::vector<std::uint32_t> start_, id_;
  std::vector<float> x_, y_, z_;
};

// What one chunk of columns of the normal search reads and writes.
struct NormalsJob {
  const NormalOptions& options;
  const ColumnGrid& grid;
  double r2, cell;
  std::size_t max_nn;
  std::vector<Eigen::Vector3f>& normals;
};

// The search and normals of columns [begin, end). Inlined into a plain and an AVX2-targeted
// wrapper, so the AVX2 kernels inline into the latter (no FMA either way: same rounding).
template <bool kAvx2>
__attribute__((always_inline)) inline void NormalsChunk(const NormalsJob& job, int begin, int end) {
  const NormalOptions& options = job.options;
  const ColumnGrid& grid = job.grid;
  const double r2 = job.r2, cell = job.cell;
  const std::size_t max_nn = job.max_nn;
  std::vector<Eigen::Vector3f>& normals = job.normals;
  const float* X = grid.x();
  const float* Y = grid.y();
  const float* Z = grid.z();
  // Candidate sets are gathered a little wider than the float bounds below use.
  constexpr double kWiden = 1 + 1e-4;
  constexpr double kGatherMargin = 1.22;
  // Runs of a column share one candidate set: shorter runs gather more often but scan
  // fewer candidates per point.
  constexpr double kRunH = 0.6;
  std::vector<ColumnGrid::Range> ranges;
  std::vector<ColumnGrid::ColumnCursor> columns, outer_columns;
  Candidates inner, outer;
  std::vector<float> d2;
  Selected sel_pts;
  std::vector<std::uint64_t> near, band;  // (float bits of d^2) << 32 | sorted index: integer order = distance order
  // Squared distance to the max_nn-th neighbour of the last point; the first guess is a
  // plane sampled at a quarter of the radius.
  float expect2 = static_cast<float>(r2 * 0.4);
  for (int col = begin; col < end; ++col) {
    // Points of the column in runs of at most `cell` in z share their candidate sets.
    const std::uint32_t cb = grid.ColumnBegin(col), ce = grid.ColumnEnd(col);
    grid.ColumnsNear(col, options.radius * kWiden, columns);
    outer_columns = columns;
    for (std::uint32_t rb = cb; rb < ce;) {
      std::uint32_t re = rb + 1;
      while (re < ce && Z[re] - Z[rb] <= static_cast<float>(cell * kRunH)) ++re;
      Eigen::Vector3f lo(X[rb], Y[rb], Z[rb]), hi = lo;
      for (std::uint32_t k = rb + 1; k < re; ++k) {
        lo = lo.cwiseMin(Eigen::Vector3f(X[k], Y[k], Z[k]));
        hi = hi.cwiseMax(Eigen::Vector3f(X[k], Y[k], Z[k]));
      }
      const double gather = std::min(options.radius, kGatherMargin * std::sqrt(static_cast<double>(expect2)));
      const bool gather_all = gather >= options.radius;
      grid.RangesNear(lo, hi, gather * kWiden, columns, ranges);
      inner.Gather(X, Y, Z, ranges);
      bool have_outer = false;
      for (std::uint32_t k = rb; k < re; ++k) {
        const float px = X[k], py = Y[k], pz = Z[k];
        const Candidates* cand = &inner;
        // Float distances pick the candidates with a bound widened by a few float ulps;
        // Open3D's double distance decides.
        float limit = static_cast<float>(gather * gather * (1 + 1e-5));
        std::size_t kept = 0;
        std::uint64_t sure_below = 0;
        for (int level = 0;; ++level) {
          if (d2.size() < cand->size + 8) d2.resize(cand->size + 8);
          // Distances, and how many fall within a ladder of bounds just around the last
          // point's max_nn-th distance: the smallest bound holding max_nn points leaves few
          // candidates beyond max_nn to drop. The last bound is the limit itself.
          float bound[kLadderSteps];
          constexpr float kAround[kLadderSteps - 1] = {0.90f * 0.90f, 0.96f * 0.96f, 1.02f * 1.02f, 1.08f * 1.08f, 1.16f * 1.16f};
          for (int b = 0; b < kLadderSteps - 1; ++b) bound[b] = std::min(limit, expect2 * kAround[b]);
          bound[kLadderSteps - 1] = limit;
          std::uint32_t within[kLadderSteps];
          if constexpr (kAvx2) {
#ifdef VITRINE_CLOUD_X86
            LadderDistancesAvx2(*cand, px, py, pz, bound, d2.data(), within);
#endif
          } else {
            LadderDistancesScalar(*cand, px, py, pz, bound, d2.data(), within);
          }
          int step = 0;
          while (step < kLadderSteps - 1 && within[step] < max_nn) ++step;
          if (level == 0 && !gather_all && within[kLadderSteps - 1] < max_nn) {  // not enough close points
            if (!have_outer) {
              grid.RangesNear(lo, hi, options.radius * kWiden, outer_columns, ranges);
              outer.Gather(X, Y, Z, ranges);
              have_outer = true;
            }
            cand = &outer;
            limit = static_cast<float>(r2 * (1 + 1e-5));
            continue;
          }
          // bound[last] == limit; a smaller step already holding max_nn points (or the
          // last one) decides which candidates are selected from.
          sel_pts.Reserve(cand->size + 8);
          if constexpr (kAvx2) {
#ifdef VITRINE_CLOUD_X86
            kept = SelectCompactAvx2(*cand, d2.data(), bound[step], sel_pts);
            std::fill_n(sel_pts.x.begin() + static_cast<std::ptrdiff_t>(kept), 4, std::numeric_limits<float>::quiet_NaN());
#endif
          } else {
            kept = SelectCompactScalar(*cand, d2.data(), bound[step], sel_pts);
          }
          if (step > 0) sure_below = static_cast<std::uint64_t>(std::bit_cast<std::uint32_t>(bound[step - 1])) << 32;
          break;
        }
        // Keys below the ladder step under the chosen one are nearer than every other key
        // and need no ordering; only the band between the two steps is selected from.
        if (near.size() < kept + 8) {
          near.resize(kept + 8);
          band.resize(kept + 8);
        }
        std::size_t n_near = 0, n_band = 0;
        if constexpr (kAvx2) {
#ifdef VITRINE_CLOUD_X86
          KeysAvx2(sel_pts, kept, px, py, pz, r2, sure_below, near.data(), band.data(), n_near, n_band);
#endif
        } else {
          KeysScalar(sel_pts, kept, px, py, pz, r2, sure_below, near.data(), band.data(), n_near, n_band);
        }
        if (n_near >= max_nn) {
          n_near = KeepNearest(near.data(), n_near, max_nn);
        } else {
          n_band = KeepNearest(band.data(), n_band, max_nn - n_near);
          std::copy_n(band.begin(), n_band, near.begin() + static_cast<std::ptrdiff_t>(n_near));
          n_near += n_band;
        }
        if (n_near < 3) continue;  // Open3D: identity covariance, normal (0, 0, 1); max_nn >= 3
        // Covariance from raw moments in double, as Open3D's ComputeCovariance.
        double m[9];
        std::uint32_t far_hi;
        if constexpr (kAvx2) {
#ifdef VITRINE_CLOUD_X86
          std::fill_n(near.begin() + static_cast<std::ptrdiff_t>(n_near), 4, std::uint64_t{grid.sentinel()});
          far_hi = MomentsAvx2(near.data(), n_near, X, Y, Z, m);
#endif
        } else {
          far_hi = MomentsScalar(near.data(), n_near, X, Y, Z, m);
        }
        // The max_nn-th distance, for the next point's bounds.
        if (n_near == max_nn) expect2 = std::bit_cast<float>(far_hi);
        const double inv_n = 1.0 / static_cast<double>(n_near);
        for (double& v : m) v *= inv_n;
        Eigen::Matrix3d cov;
        cov(0, 0) = m[3] - m[0] * m[0];
        cov(1, 1) = m[6] - m[1] * m[1];
        cov(2, 2) = m[8] - m[2] * m[2];
        cov(0, 1) = cov(1, 0) = m[4] - m[0] * m[1];
        cov(0, 2) = cov(2, 0) = m[5] - m[0] * m[2];
        cov(1, 2) = cov(2, 1) = m[7] - m[1] * m[2];
        Eigen::Vector3d nrm = SmallestEigenvector(cov);
        if (!nrm.allFinite() || nrm.norm() == 0) continue;
        nrm.normalize();
        if (options.orient_towards &&
            nrm.dot(options.orient_towards->cast<double>() - Eigen::Vector3d(px, py, pz)) < 0) {
          nrm = -nrm;
        }
        normals[grid.id(k)] = nrm.cast<float>();
      }
      rb = re;
    }
  }
}

void NormalsChunkPlain(const NormalsJob& job, int begin, int end) { NormalsChunk<false>(job, begin, end); }
#ifdef VITRINE_CLOUD_X86
__attribute__((target("avx2"))) void NormalsChunkAvx2(const NormalsJob& job, int begin, int end) { NormalsChunk<true>(job, begin, end); }
#endif

}  // namespace

std::vector<Eigen::Vector3f> EstimateNormals(const PointCloud& cloud, const NormalOptions& options) {
  options.Check();
  cloud.Check();
  std::vector<Eigen::Vector3f> normals(cloud.size(), Eigen::Vector3f(0, 0, 1));
  if (cloud.empty()) return normals;
  const double r2 = options.radius * options.radius;
  const std::size_t max_nn = static_cast<std::size_t>(options.max_neighbours);
  // Two levels. Neighbouring points have about the same distance to their max_nn-th
  // neighbour, so a run of points first gathers candidates only a little beyond the last
  // point's; a point with at least max_nn candidates that close cannot have a farther one
  // among its nearest, and only the others gather the full radius.
  const double cell = options.radius * 0.5 * (1 + 1e-3);  // widened radii still reach only two columns
  const ColumnGrid grid(cloud.points, cell, options.threads);
  const NormalsJob job{options, grid, r2, cell, max_nn, normals};
  const bool avx2 = options.simd && UseAvx2Kernels();
  ParallelFor(static_cast<int>(grid.column_count()), options.threads, [&](int begin, int end) {
#ifdef VITRINE_CLOUD_X86
    if (avx2) return NormalsChunkAvx2(job, begin, end);
#endif
    NormalsChunkPlain(job, begin, end);
  }, 16);
  return normals;
}

}  // namespace vitrine::cloud
