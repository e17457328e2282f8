#include "vitrine/cloud/filters.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {

void VoxelDownsampleOptions::Check() const {
  ProblemList problems("voxel downsample options");
  problems.Require(voxel_size > 0 && std::isfinite(voxel_size), "voxel_size must be > 0");
  problems.ThrowIfAny();
}

void RadiusOutlierOptions::Check() const {
  ProblemList problems("radius outlier options");
  problems.Require(radius > 0 && std::isfinite(radius), "radius must be > 0");
  problems.Require(min_neighbours >= 0, "min_neighbours must be >= 0");
  problems.ThrowIfAny();
}

void NormalOptions::Check() const {
  ProblemList problems("normal estimation options");
  problems.Require(radius > 0 && std::isfinite(radius), "radius must be > 0");
  problems.Require(max_neighbours >= 3, "max_neighbours must be >= 3");
  problems.ThrowIfAny();
}

PointCloud VoxelDownsample(const PointCloud& cloud, const VoxelDownsampleOptions& options) {
  options.Check();
  cloud.Check();
  if (cloud.empty()) return {};
  const Bounds b = cloud.ComputeBounds();
  const double vs = options.voxel_size;
  // Open3D: origin = min_bound - voxel/2, index = floor((p - origin) / voxel), all in double.
  const Eigen::Vector3d origin = b.min.cast<double>() - Eigen::Vector3d::Constant(vs * 0.5);
  const Eigen::Vector3d extent = (b.max.cast<double>() - origin) / vs;
  if (extent.maxCoeff() >= static_cast<double>(kMaxCellIndex)) {
    throw OptionsError("voxel_size too small for the cloud's extent");
  }
  const std::size_t n = cloud.size();
  const bool has_c = cloud.HasColors(), has_n = cloud.HasNormals();
  // One pass, no per-point temporaries: voxel id through a small direct-mapped cache
  // of recent voxels (neighbouring pixels and rows of a depth frame hit the same
  // voxels), the big hash table only on a cache miss; sums accumulate on the way.
  CellMap map(std::max<std::size_t>(1024, n / 8));
  constexpr std::size_t kCache = 1 << 12;
  std::vector<std::uint64_t> cache_key(kCache, ~0ull);
  std::vector<std::uint32_t> cache_id(kCache, 0);
  std::vector<Eigen::Vector3d> sum, nsum;
  std::vector<std::uint32_t> count;
  std::vector<std::array<std::uint32_t, 3>> csum;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d r = (cloud.points[i].cast<double>() - origin) / vs;
    const std::uint64_t key = PackCell(static_cast<int>(std::floor(r.x())), static_cast<int>(std::floor(r.y())),
                                       static_cast<int>(std::floor(r.z())));
    const std::size_t slot = (key ^ (key >> 19) ^ (key >> 40)) & (kCache - 1);
    std::uint32_t id;
    if (cache_key[slot] == key) {
      id = cache_id[slot];
    } else {
      id = map.FindOrInsert(key, static_cast<std::uint32_t>(sum.size()));
      if (id == sum.size()) {
        sum.emplace_back(Eigen::Vector3d::Zero());
        count.push_back(0);
        if (has_c) csum.push_back({0, 0, 0});
        if (has_n) nsum.emplace_back(Eigen::Vector3d::Zero());
      }
      cache_key[slot] = key;
      cache_id[slot] = id;
    }
    sum[id] += cloud.points[i].cast<double>();
    ++count[id];
    if (has_c) {
      csum[id][0] += cloud.colors[i].r;
      csum[id][1] += cloud.colors[i].g;
      csum[id][2] += cloud.colors[i].b;
    }
    if (has_n) nsum[id] += cloud.normals[i].cast<double>();
  }
  const std::size_t m = sum.size();
  PointCloud out;
  out.points.resize(m);
  for (std::size_t v = 0; v < m; ++v) out.points[v] = (sum[v] / count[v]).cast<float>();
  if (has_c) {
    out.colors.resize(m);
    for (std::size_t v = 0; v < m; ++v) {
      const std::uint32_t c = count[v];
      out.colors[v] = {static_cast<std::uint8_t>((2 * csum[v][0] + c) / (2 * c)),
                       static_cast<std::uint8_t>((2 * csum[v][1] + c) / (2 * c)),
                       static_cast<std::uint8_t>((2 * csum[v][2] + c) / (2 * c))};
    }
  }
  if (has_n) {
    out.normals.resize(m);
    for (std::size_t v = 0; v < m; ++v) {
      const double len = nsum[v].norm();
      out.normals[v] = len > 0 ? (nsum[v] / len).cast<float>() : Eigen::Vector3f(0, 0, 1);
    }
  }
  return out;
}

std::vector<std::uint32_t> RadiusOutlierInliers(const PointCloud& cloud, const RadiusOutlierOptions& options) {
  options.Check();
  cloud.Check();
  if (cloud.empty()) return {};
  const PointGrid grid(cloud.points, options.radius);
  const double r2 = options.radius * options.radius;
  const std::uint32_t need = static_cast<std::uint32_t>(options.min_neighbours) + 1;
  std::vector<std::uint8_t> keep(cloud.size(), 0);
  const auto& order = grid.order();
  ParallelFor(static_cast<int>(order.size()), options.threads, [&](int begin, int end) {
    for (int k = begin; k < end; ++k) {
      const std::uint32_t i = order[k];  // cell order: neighbours stay in cache
      const Eigen::Vector3d p = cloud.points[i].cast<double>();
      std::uint32_t found = 0;
      grid.ForEachNeighbourCell(cloud.points[i], options.radius, [&](const Eigen::Vector3f* pts, const std::uint32_t*,
                                                                      std::uint32_t count) {
        for (std::uint32_t j = 0; j < count; ++j) {
          // Same expression as nanoflann's L2 metric in double, strict < like its radius set.
          const Eigen::Vector3f& q = pts[j];
          const double dx = p.x() - q.x(), dy = p.y() - q.y(), dz = p.z() - q.z();
          if (dx * dx + dy * dy + dz * dz < r2 && ++found >= need) return false;  // early exit
        }
        return true;
      });
      keep[i] = found >= need;
    }
  }, 256);
  std::vector<std::uint32_t> inliers;
  for (std::uint32_t i = 0; i < keep.size(); ++i) {
    if (keep[i]) inliers.push_back(i);
  }
  return inliers;
}

PointCloud RemoveRadiusOutliers(const PointCloud& cloud, const RadiusOutlierOptions& options) {
  return cloud.Select(RadiusOutlierInliers(cloud, options));
}

std::vector<Eigen::Vector3f> EstimateNormals(const PointCloud& cloud, const NormalOptions& options) {
  options.Check();
  cloud.Check();
  std::vector<Eigen::Vector3f> normals(cloud.size(), Eigen::Vector3f(0, 0, 1));
  if (cloud.empty()) return normals;
  // Work cell by cell: the candidates near a cell are gathered once into contiguous
  // arrays and shared by all of its points. Half-radius cells keep that set tight.
  const PointGrid grid(cloud.points, options.radius / 2);
  const float r2 = static_cast<float>(options.radius * options.radius);
  const std::size_t max_nn = static_cast<std::size_t>(options.max_neighbours);
  const auto& sorted = grid.sorted();
  const auto& order = grid.order();
  // Two levels: the max_nn nearest usually lie within half the radius (dense, thick
  // depth-camera surfaces); when at least max_nn points are that close, no point
  // farther out can be among the nearest, so the wider set is gathered only when needed.
  const double r_inner = options.radius * 0.5;
  const float r2_inner = static_cast<float>(r_inner * r_inner);
  ParallelFor(static_cast<int>(grid.cell_count()), options.threads, [&](int begin, int end) {
    std::vector<float> ix, iy, iz, ox, oy, oz;  // inner and full candidate sets (SoA)
    std::vector<std::pair<float, std::uint32_t>> near;
    auto gather = [&](int c, double radius, std::vector<float>& vx, std::vector<float>& vy, std::vector<float>& vz) {
      vx.clear();
      vy.clear();
      vz.clear();
      grid.ForEachCellNear(c, radius, [&](const Eigen::Vector3f* pts, const std::uint32_t*, std::uint32_t count) {
        for (std::uint32_t j = 0; j < count; ++j) {
          vx.push_back(pts[j].x());
          vy.push_back(pts[j].y());
          vz.push_back(pts[j].z());
        }
      });
    };
    for (int c = begin; c < end; ++c) {
      gather(c, r_inner, ix, iy, iz);
      bool have_outer = false;
      for (std::uint32_t k = grid.CellBegin(c); k < grid.CellEnd(c); ++k) {
        const Eigen::Vector3f p = sorted[k];
        const float *cx = ix.data(), *cy = iy.data(), *cz = iz.data();
        std::size_t nc = ix.size();
        float limit = r2_inner;
        for (int level = 0; level < 2; ++level) {
          near.clear();
          for (std::size_t j = 0; j < nc; ++j) {
            const float dx = cx[j] - p.x(), dy = cy[j] - p.y(), dz = cz[j] - p.z();
            const float d2 = dx * dx + dy * dy + dz * dz;
            if (d2 <= limit) near.emplace_back(d2, static_cast<std::uint32_t>(j));
          }
          if (near.size() >= max_nn || level == 1) break;
          if (!have_outer) {
            gather(c, options.radius, ox, oy, oz);
            have_outer = true;
          }
          cx = ox.data();
          cy = oy.data();
          cz = oz.data();
          nc = ox.size();
          limit = r2;
        }
        if (near.size() > max_nn) {
          std::nth_element(near.begin(), near.begin() + (max_nn - 1), near.end());
          near.resize(max_nn);
        }
        if (near.size() < 3) continue;
        // Covariance about the neighbourhood mean, relative to p for precision.
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
        for (const auto& [d2, j] : near) {
          const Eigen::Vector3d q(cx[j] - p.x(), cy[j] - p.y(), cz[j] - p.z());
          mean += q;
          cov.noalias() += q * q.transpose();
        }
        const double inv_n = 1.0 / static_cast<double>(near.size());
        mean *= inv_n;
        cov = cov * inv_n - mean * mean.transpose();
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
        solver.computeDirect(cov, Eigen::ComputeEigenvectors);
        Eigen::Vector3d nrm = solver.eigenvectors().col(0);  // eigenvalues ascending
        if (!nrm.allFinite() || nrm.norm() == 0) continue;
        nrm.normalize();
        if (options.orient_towards && nrm.dot(options.orient_towards->cast<double>() - p.cast<double>()) < 0) nrm = -nrm;
        normals[order[k]] = nrm.cast<float>();
      }
    }
  }, 16);
  return normals;
}

}  // namespace vitrine::cloud
