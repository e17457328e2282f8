#include "vitrine/cloud/filters.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>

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

namespace {

// Sums of one voxel. Points are added in cloud order, as Open3D adds them, so the
// double sums (and the centroids) are the same numbers Open3D computes.
struct VoxelAcc {
  double x = 0, y = 0, z = 0;
  std::uint32_t count = 0, first = 0;  // first: index of the voxel's first point
  std::uint32_t r = 0, g = 0, b = 0;
};

// Voxels are grouped into tiles of kTile^3 voxels; a tile's voxels are found through
// a dense table, so no voxel-level hashing is needed at all.
constexpr int kTileShift = 4;
constexpr std::uint32_t kTile = 1u << kTileShift;
constexpr std::uint32_t kTileMask = kTile - 1;
constexpr std::size_t kTileVoxels = std::size_t{1} << (3 * kTileShift);

// The points of one tile found by one thread: runs [begin, end) of consecutive
// indices, in index order (consecutive pixels of a depth frame mostly share a tile,
// so this is far smaller than a list of indices).
struct TilePart {
  std::uint64_t key = 0;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> runs;
};

// floor((c - o) / voxel) exactly as the division rounds it (Open3D divides; the floor
// must see the same rounded quotient), at the cost of a multiplication: the product
// with 1/voxel is within a few ulp (< 1e-9 for indices < 2^20) of the rounded
// quotient, so only a product that close to an integer can floor differently and is
// redone with the division. The quotient is >= 1/2, so truncation is the floor.
struct VoxelIndexer {
  double origin, voxel, inv;
  std::uint32_t operator()(float c) const {
    const double r = static_cast<double>(c) - origin;
    const double q = r * inv;
    const auto t = static_cast<std::uint32_t>(q);
    const double f = q - t;
    if (f > 1e-8 && f < 1 - 1e-8) [[likely]] return t;
    return static_cast<std::uint32_t>(r / voxel);
  }
};

// Min/max bound of the cloud (one parallel pass that also rejects non-finite points).
Bounds CheckedBounds(const PointCloud& cloud, int threads) {
  const std::size_t n = cloud.size();
  if (n > std::numeric_limits<std::uint32_t>::max() - 1) throw InputError("point cloud", "more than 2^32 - 2 points");
  constexpr int kChunk = 1 << 16;
  const int chunks = static_cast<int>((n + kChunk - 1) / kChunk);
  std::vector<Bounds> part(chunks);
  std::vector<std::uint8_t> bad(chunks, 0);
  ParallelFor(chunks, threads, [&](int begin, int end) {
    for (int c = begin; c < end; ++c) {
      Eigen::Array3f lo = Eigen::Array3f::Constant(std::numeric_limits<float>::infinity()), hi = -lo;
      Eigen::Array3f finite = Eigen::Array3f::Zero();  // p - p is 0 for finite p, NaN otherwise
      const std::size_t e = std::min(n, static_cast<std::size_t>(c + 1) * kChunk);
      for (std::size_t i = static_cast<std::size_t>(c) * kChunk; i < e; ++i) {
        const Eigen::Array3f p = cloud.points[i].array();
        lo = lo.min(p);
        hi = hi.max(p);
        finite += p - p;
      }
      part[c].min = lo.matrix();
      part[c].max = hi.matrix();
      bad[c] = !(finite == 0).all();
    }
  }, 1);
  Bounds b;
  for (int c = 0; c < chunks; ++c) {
    if (bad[c]) {
      for (std::size_t i = static_cast<std::size_t>(c) * kChunk; i < n; ++i) {
        if (!cloud.points[i].allFinite()) throw InputError("point cloud", fmt::format("point {} is not finite", i));
      }
    }
    b.Add(part[c].min);
    b.Add(part[c].max);
  }
  return b;
}

}  // namespace

PointCloud VoxelDownsample(const PointCloud& cloud, const VoxelDownsampleOptions& options) {
  options.Check();
  if (cloud.HasColors() && cloud.colors.size() != cloud.size()) cloud.Check();  // throws the size error
  if (cloud.HasNormals() && cloud.normals.size() != cloud.size()) cloud.Check();
  if (cloud.empty()) return {};
  const int threads = ResolveThreadCount(options.threads);
  const Bounds b = CheckedBounds(cloud, threads);
  const double vs = options.voxel_size;
  // Open3D: origin = min_bound - voxel/2, index = floor((p - origin) / voxel), all in double.
  const Eigen::Vector3d origin = b.min.cast<double>() - Eigen::Vector3d::Constant(vs * 0.5);
  const Eigen::Vector3d extent = (b.max.cast<double>() - origin) / vs;
  if (!(extent.maxCoeff() < static_cast<double>(kMaxCellIndex))) {
    const Eigen::Vector3f size = b.max - b.min;
    throw InputError("point cloud", fmt::format("its extent ({:.3g} x {:.3g} x {:.3g}) spans more than {} voxels of {:.3g} "
                                                "along an axis: the voxel size is too small for the cloud's extent",
                                                size.x(), size.y(), size.z(), kMaxCellIndex, vs));
  }
  const std::size_t n = cloud.size();
  const bool has_c = cloud.HasColors(), has_n = cloud.HasNormals();

  // Why two passes: a voxel map over the whole cloud does not fit in cache, and a cloud
  // of overlapping depth frames revisits every voxel once per frame, each visit a cache
  // miss. So points are first binned by tile (a counting-sort-like pass that keeps index
  // order), then each tile is accumulated on its own with its voxels in L1/L2.
  //
  // Pass 1, parallel over contiguous point chunks: the tile of each point (as runs of
  // consecutive points per tile) and its voxel within the tile.
  const int chunks = static_cast<int>(std::min<std::size_t>(threads, std::max<std::size_t>(1, n >> 16)));
  std::vector<std::vector<TilePart>> parts(chunks);
  std::vector<std::uint16_t> local(n);  // voxel of each point within its tile
  const VoxelIndexer fx{origin.x(), vs, 1.0 / vs}, fy{origin.y(), vs, 1.0 / vs}, fz{origin.z(), vs, 1.0 / vs};
  ParallelFor(chunks, chunks, [&](int c_begin, int c_end) {
    for (int c = c_begin; c < c_end; ++c) {
      const std::size_t begin = n * c / chunks, end = n * (c + 1) / chunks;
      CellMap tiles(1024);
      std::vector<TilePart>& mine = parts[c];
      std::uint64_t last_key = ~0ull;
      std::vector<std::pair<std::uint32_t, std::uint32_t>>* runs = nullptr;
      for (std::size_t i = begin; i < end; ++i) {
        const Eigen::Vector3f& p = cloud.points[i];
        const std::uint32_t ix = fx(p.x()), iy = fy(p.y()), iz = fz(p.z());
        local[i] = static_cast<std::uint16_t>((ix & kTileMask) | ((iy & kTileMask) << kTileShift) | ((iz & kTileMask) << (2 * kTileShift)));
        const std::uint64_t key = (static_cast<std::uint64_t>(ix >> kTileShift) << 42) |
                                  (static_cast<std::uint64_t>(iy >> kTileShift) << 21) | (iz >> kTileShift);
        if (key != last_key) {
          last_key = key;
          const std::uint32_t t = tiles.FindOrInsert(key, static_cast<std::uint32_t>(mine.size()));
          if (t == mine.size()) mine.emplace_back().key = key;
          runs = &mine[t].runs;
          runs->emplace_back(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(i));
        }
        ++runs->back().second;
      }
    }
  }, 1);
  // Tiles over all chunks, each with its parts in chunk order (= point order).
  CellMap tile_index(1024);
  std::vector<std::vector<const std::vector<std::pair<std::uint32_t, std::uint32_t>>*>> tiles;
  for (const auto& chunk : parts) {
    for (const TilePart& tp : chunk) {
      const std::uint32_t t = tile_index.FindOrInsert(tp.key, static_cast<std::uint32_t>(tiles.size()));
      if (t == tiles.size()) tiles.emplace_back();
      tiles[t].push_back(&tp.runs);
    }
  }

  // Pass 2, parallel over tiles: accumulate each tile through a dense table of its voxels.
  const int nt = static_cast<int>(tiles.size());
  std::vector<std::vector<VoxelAcc>> acc(nt);
  std::vector<std::vector<Eigen::Vector3d>> nsum(has_n ? nt : 0);
  ParallelFor(nt, threads, [&](int t_begin, int t_end) {
    std::vector<std::uint32_t> slot(kTileVoxels, 0);  // voxel id + 1 in the tile, 0 = none
    for (int t = t_begin; t < t_end; ++t) {
      std::vector<VoxelAcc>& a = acc[t];
      std::vector<Eigen::Vector3d>* ns = has_n ? &nsum[t] : nullptr;
      std::vector<std::uint16_t> used;
      for (const auto* runs : tiles[t]) {
        const std::size_t nr = runs->size();
        for (std::size_t k = 0; k < nr; ++k) {
          const auto [run_begin, run_end] = (*runs)[k];
          // A tile's runs lie scattered over the cloud (one per frame and row): the next
          // run's first points are fetched while this one is summed.
          if (k + 1 < nr) {
            const std::uint32_t next = (*runs)[k + 1].first;
            __builtin_prefetch(&cloud.points[next]);
            __builtin_prefetch(&local[next]);
            if (has_c) __builtin_prefetch(&cloud.colors[next]);
          }
          for (std::uint32_t i = run_begin; i < run_end; ++i) {
          const Eigen::Vector3f& p = cloud.points[i];
          const std::uint32_t l = local[i];
          std::uint32_t& s = slot[l];
          if (s == 0) {
            a.emplace_back().first = i;
            if (ns) ns->emplace_back(Eigen::Vector3d::Zero());
            s = static_cast<std::uint32_t>(a.size());
            used.push_back(static_cast<std::uint16_t>(l));
          }
          VoxelAcc& v = a[s - 1];
          v.x += p.x();
          v.y += p.y();
          v.z += p.z();
          ++v.count;
          if (has_c) {
            v.r += cloud.colors[i].r;
            v.g += cloud.colors[i].g;
            v.b += cloud.colors[i].b;
          }
          if (ns) (*ns)[s - 1] += cloud.normals[i].cast<double>();
          }
        }
      }
      for (const auto u : used) slot[u] = 0;  // reset only what was touched (sparse tiles stay cheap)
    }
  }, 4);

  // Output in order of each voxel's first point. First indices are distinct, so a
  // two-pass (16-bit digits) radix sort of (first << 32 | voxel ref) orders them; the
  // ref is the voxel's position in the tile-by-tile concatenation.
  std::vector<std::uint32_t> tile_offset(nt + 1, 0);
  for (int t = 0; t < nt; ++t) tile_offset[t + 1] = tile_offset[t] + static_cast<std::uint32_t>(acc[t].size());
  const std::size_t m = tile_offset[nt];
  std::vector<std::uint64_t> refs(m), tmp(m);
  std::vector<std::uint32_t> tile_of(m);
  for (int t = 0; t < nt; ++t) {
    for (std::uint32_t v = 0; v < acc[t].size(); ++v) {
      const std::uint32_t ref = tile_offset[t] + v;
      refs[ref] = (static_cast<std::uint64_t>(acc[t][v].first) << 32) | ref;
      tile_of[ref] = static_cast<std::uint32_t>(t);
    }
  }
  for (int shift = 32; shift < 64; shift += 16) {
    std::vector<std::size_t> count((1 << 16) + 1, 0);
    for (const auto r : refs) ++count[((r >> shift) & 0xffff) + 1];
    for (std::size_t d = 1; d < count.size(); ++d) count[d] += count[d - 1];
    for (const auto r : refs) tmp[count[(r >> shift) & 0xffff]++] = r;
    refs.swap(tmp);
  }
  PointCloud out;
  out.points.resize(m);
  if (has_c) out.colors.resize(m);
  if (has_n) out.normals.resize(m);
  auto round_mean = [](std::uint32_t sum, std::uint32_t c) {  // round half up
    return static_cast<std::uint8_t>((2 * static_cast<std::uint64_t>(sum) + c) / (2 * static_cast<std::uint64_t>(c)));
  };
  ParallelFor(static_cast<int>(m), threads, [&](int begin, int end) {
    for (int o = begin; o < end; ++o) {
      const auto ref = static_cast<std::uint32_t>(refs[o]);
      const std::uint32_t t = tile_of[ref], v = ref - tile_offset[t];
      const VoxelAcc& a = acc[t][v];
      const double c = static_cast<double>(a.count);
      out.points[o] = Eigen::Vector3f(static_cast<float>(a.x / c), static_cast<float>(a.y / c), static_cast<float>(a.z / c));
      if (has_c) out.colors[o] = {round_mean(a.r, a.count), round_mean(a.g, a.count), round_mean(a.b, a.count)};
      if (has_n) {
        const Eigen::Vector3d& ns = nsum[t][v];
        const double len = ns.norm();
        out.normals[o] = len > 0 ? (ns / len).cast<float>() : Eigen::Vector3f(0, 0, 1);
      }
    }
  }, 4096);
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

}  // namespace vitrine::cloud
