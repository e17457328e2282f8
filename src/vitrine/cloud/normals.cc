#include "vitrine/cloud/normals.h"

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
  constexpr double kTwoThirdsPi = 2.09439510239319549;
  const double beta2 = std::cos(angle) * 2, beta0 = std::cos(angle + kTwoThirdsPi) * 2, beta1 = -(beta0 + beta2);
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
// column runs. Eight +inf slots follow the last candidate, so whole vectors can be read.
struct Candidates {
  std::vector<float> x, y, z;
  std::vector<std::uint32_t> id;  // the point's index in the grid's order
  std::size_t size = 0;

  template <typename RangeT>
  void Gather(const float* X, const float* Y, const float* Z, const std::vector<RangeT>& ranges) {
    size = 0;
    for (const auto& r : ranges) size += r.end - r.begin;
    constexpr float kInf = std::numeric_limits<float>::infinity();
    x.resize(size + 8);
    y.resize(size + 8);
    z.resize(size + 8);
    id.resize(size);
    std::size_t t = 0;
    for (const auto& r : ranges) {
      const std::size_t n = r.end - r.begin;
      std::copy_n(X + r.begin, n, x.begin() + static_cast<std::ptrdiff_t>(t));
      std::copy_n(Y + r.begin, n, y.begin() + static_cast<std::ptrdiff_t>(t));
      std::copy_n(Z + r.begin, n, z.begin() + static_cast<std::ptrdiff_t>(t));
      for (std::uint32_t j = r.begin; j < r.end; ++j) id[t++] = j;
    }
    std::fill_n(x.begin() + static_cast<std::ptrdiff_t>(size), 8, kInf);
    std::fill_n(y.begin() + static_cast<std::ptrdiff_t>(size), 8, kInf);
    std::fill_n(z.begin() + static_cast<std::ptrdiff_t>(size), 8, kInf);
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

// Positions of the candidates with d2 <= keep, in order; sel needs 8 spare slots.
std::size_t SelectWithinScalar(const float* d2, std::size_t n, float keep, std::uint32_t* sel) {
  std::size_t kept = 0;
  for (std::uint32_t t = 0; t < n; ++t) {  // branch-free compaction
    sel[kept] = t;
    kept += d2[t] <= keep;
  }
  return kept;
}

#ifdef VITRINE_CLOUD_X86
__attribute__((target("avx2"))) std::uint32_t NegatedLaneSum(__m256i v) {
  alignas(32) std::int32_t lanes[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), v);
  std::int32_t s = 0;
  for (const std::int32_t l : lanes) s += l;
  return static_cast<std::uint32_t>(-s);
}

// No FMA on purpose: the same rounding as the scalar kernel, so both pick the same candidates.
// The +inf padding counts nowhere.
__attribute__((target("avx2"))) void LadderDistancesAvx2(const Candidates& c, float px, float py, float pz, const float* bound,
                                                        float* d2, std::uint32_t* within) {
  const __m256 vx = _mm256_set1_ps(px), vy = _mm256_set1_ps(py), vz = _mm256_set1_ps(pz);
  __m256i count[kLadderSteps];  // minus the counts (compare masks are -1)
  for (int b = 0; b < kLadderSteps; ++b) count[b] = _mm256_setzero_si256();
  const float *X = c.x.data(), *Y = c.y.data(), *Z = c.z.data();
  for (std::size_t t = 0; t < c.size; t += 8) {
    const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(X + t), vx);
    const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(Y + t), vy);
    const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(Z + t), vz);
    const __m256 e = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    _mm256_storeu_ps(d2 + t, e);
    for (int b = 0; b < kLadderSteps; ++b) {
      count[b] = _mm256_add_epi32(count[b], _mm256_castps_si256(_mm256_cmp_ps(e, _mm256_set1_ps(bound[b]), _CMP_LE_OQ)));
    }
  }
  for (int b = 0; b < kLadderSteps; ++b) within[b] = NegatedLaneSum(count[b]);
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

// d2 past n must be +inf (as LadderDistancesAvx2 leaves it).
__attribute__((target("avx2"))) std::size_t SelectWithinAvx2(const float* d2, std::size_t n, float keep, std::uint32_t* sel) {
  const auto& table = CompressTable();
  const __m256 vk = _mm256_set1_ps(keep);
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  std::size_t kept = 0;
  for (std::size_t t = 0; t < n; t += 8) {
    const int mask = _mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(d2 + t), vk, _CMP_LE_OQ));
    const __m256i pos = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(table[mask])));
    const __m256i idx = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(t)), _mm256_permutevar8x32_epi32(lane, pos));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(sel + kept), idx);
    kept += static_cast<std::size_t>(std::popcount(static_cast<unsigned>(mask)));
  }
  return kept;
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
      const std::int64_t cx = CellX(points[i].x()), cy = CellY(points[i].y());
      if (cx >= kMaxCellIndex || cy >= kMaxCellIndex) throw OptionsError("neighbour search radius too small for the cloud's extent");
      keys[i] = ColumnKey(static_cast<int>(cx), static_cast<int>(cy));
    }
    CellBins bins = BinByCell(keys, columns_);
    start_ = std::move(bins.start);
    id_ = std::move(bins.order);
    for (const std::uint64_t key : bins.keys) {
      col_x_.push_back(static_cast<int>(key >> 32));
      col_y_.push_back(static_cast<int>(static_cast<std::uint32_t>(key)));
    }
    x_.resize(n);
    y_.resize(n);
    z_.resize(n);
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
  std::int64_t CellX(float x) const { return static_cast<std::int64_t>(std::floor((static_cast<double>(x) - ox_) * inv_cell_)); }
  std::int64_t CellY(float y) const { return static_cast<std::int64_t>(std::floor((static_cast<double>(y) - oy_) * inv_cell_)); }
  static std::uint64_t ColumnKey(int cx, int cy) { return (static_cast<std::uint64_t>(cx) << 32) | static_cast<std::uint32_t>(cy); }

  double cell_, inv_cell_;
  double ox_ = 0, oy_ = 0;
  CellMap columns_;
  std::vector<int> col_x_, col_y_;
  std::vector<std::uint32_t> start_, id_;
  std::vector<float> x_, y_, z_;
};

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
  const float* X = grid.x();
  const float* Y = grid.y();
  const float* Z = grid.z();
  // Candidate sets are gathered a little wider than the float bounds below use.
  constexpr double kWiden = 1 + 1e-4;
  constexpr double kGatherMargin = 1.22;
  const bool avx2 = options.simd && UseAvx2Kernels();
  ParallelFor(static_cast<int>(grid.column_count()), options.threads, [&](int begin, int end) {
    std::vector<ColumnGrid::Range> ranges;
    std::vector<ColumnGrid::ColumnCursor> columns, outer_columns;
    Candidates inner, outer;
    std::vector<float> d2;
    std::vector<std::uint32_t> sel;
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
        while (re < ce && Z[re] - Z[rb] <= static_cast<float>(cell)) ++re;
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
            d2.resize(cand->size + 8);
            sel.resize(cand->size + 8);
            // Distances, and how many fall within a ladder of bounds just around the last
            // point's max_nn-th distance: the smallest bound holding max_nn points leaves few
            // candidates beyond max_nn to drop. The last bound is the limit itself.
            float bound[kLadderSteps];
            constexpr float kAround[kLadderSteps - 1] = {0.90f * 0.90f, 0.96f * 0.96f, 1.02f * 1.02f, 1.08f * 1.08f, 1.16f * 1.16f};
            for (int b = 0; b < kLadderSteps - 1; ++b) bound[b] = std::min(limit, expect2 * kAround[b]);
            bound[kLadderSteps - 1] = limit;
            std::uint32_t within[kLadderSteps];
            if (avx2) {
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
            if (avx2) {
#ifdef VITRINE_CLOUD_X86
              kept = SelectWithinAvx2(d2.data(), cand->size, bound[step], sel.data());
#endif
            } else {
              kept = SelectWithinScalar(d2.data(), cand->size, bound[step], sel.data());
            }
            if (step > 0) sure_below = static_cast<std::uint64_t>(std::bit_cast<std::uint32_t>(bound[step - 1])) << 32;
            break;
          }
          // Keys below the ladder step under the chosen one are nearer than every other key
          // and need no ordering; only the band between the two steps is selected from.
          near.resize(kept);
          band.resize(kept);
          std::size_t n_near = 0, n_band = 0;
          for (std::size_t t = 0; t < kept; ++t) {
            const std::uint32_t c = sel[t], j = cand->id[c];
            // Open3D's distance: double differences of the float coordinates, summed x, y, z;
            // it keeps the nearest max_nn with d^2 < r^2.
            const double ex = static_cast<double>(cand->x[c]) - px, ey = static_cast<double>(cand->y[c]) - py,
                         ez = static_cast<double>(cand->z[c]) - pz;
            const double e2 = ex * ex + ey * ey + ez * ez;
            const std::uint64_t key = (static_cast<std::uint64_t>(std::bit_cast<std::uint32_t>(static_cast<float>(e2))) << 32) | j;
            const bool in = e2 < r2, sure = key < sure_below;
            near[n_near] = key;
            band[n_band] = key;
            n_near += in && sure;
            n_band += in && !sure;
          }
          if (n_near >= max_nn) {
            n_near = KeepNearest(near.data(), n_near, max_nn);
          } else {
            n_band = KeepNearest(band.data(), n_band, max_nn - n_near);
            std::copy_n(band.begin(), n_band, near.begin() + static_cast<std::ptrdiff_t>(n_near));
            n_near += n_band;
          }
          near.resize(n_near);
          if (n_near == max_nn) {  // the max_nn-th distance, for the next point's bounds
            std::uint64_t far = 0;
            for (const std::uint64_t e : near) far = std::max(far, e);
            expect2 = std::bit_cast<float>(static_cast<std::uint32_t>(far >> 32));
          }
          if (near.size() < 3) continue;  // Open3D: identity covariance, normal (0, 0, 1)
          // Covariance from raw moments in double, as Open3D's ComputeCovariance.
          double m[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
          for (const std::uint64_t e : near) {
            const auto j = static_cast<std::uint32_t>(e);
            const double x = X[j], y = Y[j], z = Z[j];
            m[0] += x;
            m[1] += y;
            m[2] += z;
            m[3] += x * x;
            m[4] += x * y;
            m[5] += x * z;
            m[6] += y * y;
            m[7] += y * z;
            m[8] += z * z;
          }
          const double inv_n = 1.0 / static_cast<double>(near.size());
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
  }, 16);
  return normals;
}

}  // namespace vitrine::cloud
