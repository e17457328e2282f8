#include "vitrine/cloud/voxel_map.h"

#include <chrono>
#include <cmath>
#include <limits>

#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {
namespace {

struct Cell {
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();  // sum of positions (divided by `n`)
  float n = 0;                                    // points summed (saturates, see Add)
  std::array<float, 3> rgb{0, 0, 0};              // sum of colours
  std::uint16_t hits = 0, misses = 0;  // frames that saw a point in / through the voxel
  std::uint64_t key = 0;
};

// floor() for |x| < 2^31 without a libm call (no SSE4.1 rounding in the baseline build).
inline int FloorInt(float x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<float>(i) > x);
}

}  // namespace

// Points of one Insert() call summed per voxel.
struct Bin {
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();
  float n = 0;
  std::array<float, 3> rgb{0, 0, 0};
  std::uint64_t key = 0;
};

struct VoxelMap::Impl {
  CellMap index{1024};
  std::vector<Cell> cells;  // dense; removal swaps the last cell into the hole
  // Scratch kept between calls (no per-frame allocation).
  CellMap bin_index{4096};
  std::vector<Bin> bins;  // the last Insert()'s points summed per voxel
  std::vector<std::uint8_t> is_new;  // per bin: its voxel is not in the map yet

  void UpdateFromBins(const VoxelMapOptions& options);

  void Remove(std::uint32_t id) {
    index.Erase(cells[id].key);
    const std::uint32_t last = static_cast<std::uint32_t>(cells.size() - 1);
    if (id != last) {
      cells[id] = cells[last];
      index.Erase(cells[id].key);
      index.FindOrInsert(cells[id].key, id);
    }
    cells.pop_back();
  }
};

void VoxelMapOptions::Check() const {
  ProblemList problems("voxel map options");
  problems.Require(voxel_size > 0 && std::isfinite(voxel_size), "voxel_size must be > 0");
  problems.Require(free_margin >= 0, "free_margin must be >= 0");
  problems.Require(noise_sigmas >= 0, "noise_sigmas must be >= 0");
  problems.Require(free_window >= 1, "free_window must be >= 1");
  problems.Require(min_misses >= 1, "min_misses must be >= 1");
  problems.Require(min_hits >= 1, "min_hits must be >= 1");
  problems.Require(max_count >= 1 && max_count <= 65535, "max_count must be in [1, 65535]");
  problems.Require(miss_ratio > 0, "miss_ratio must be > 0");
  problems.ThrowIfAny();
}

VoxelMap::VoxelMap(const VoxelMapOptions& options) : options_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
}
VoxelMap::~VoxelMap() = default;
VoxelMap::VoxelMap(VoxelMap&&) noexcept = default;
VoxelMap& VoxelMap::operator=(VoxelMap&&) noexcept = default;

std::size_t VoxelMap::size() const { return impl_->cells.size(); }
std::size_t VoxelMap::MemoryBytes() const { return impl_->cells.capacity() * sizeof(Cell) + impl_->index.MemoryBytes(); }

void VoxelMap::Insert(const std::vector<Eigen::Vector3f>& points, const std::vector<Rgb>& colors) {
  if (!colors.empty() && colors.size() != points.size()) throw InputError("map insert", "colour count differs from point count");
  const float inv = static_cast<float>(1.0 / options_.voxel_size);
  Impl& im = *impl_;
  // 1. Sum the points per voxel in a small frame-sized table: neighbouring pixels fall
  // in the same voxel, so the big map is then touched once per voxel, not per point.
  im.bin_index.Clear();
  im.bins.clear();
  std::uint64_t last_key = ~0ull;
  std::uint32_t bin = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f s = points[i] * inv;
    if (!(s.cwiseAbs().maxCoeff() < kMaxCellIndex - 1)) continue;  // non-finite or off the grid
    const std::uint64_t key = PackCell(FloorInt(s.x()), FloorInt(s.y()), FloorInt(s.z()));
    if (key != last_key) {
      last_key = key;
      bin = im.bin_index.FindOrInsert(key, static_cast<std::uint32_t>(im.bins.size()));
      if (bin == im.bins.size()) im.bins.emplace_back().key = key;
    }
    Bin& b = im.bins[bin];
    b.sum += points[i];
    b.n += 1;
    if (!colors.empty()) {
      b.rgb[0] += colors[i].r;
      b.rgb[1] += colors[i].g;
      b.rgb[2] += colors[i].b;
    }
  }
  // 2. One update per touched voxel; each counts one hit for this frame.
  im.UpdateFromBins(options_);
}

void VoxelMap::InsertBinsOf(const VoxelMap& finer) {
  // The finer map's last frame, already summed per (smaller) voxel: re-binning those
  // sums costs a fraction of binning the points again. Bin centroids lie inside their
  // voxels, which for voxel sizes that divide this map's lie in one voxel here.
  const float inv = static_cast<float>(1.0 / options_.voxel_size);
  Impl& im = *impl_;
  im.bin_index.Clear();
  im.bins.clear();
  for (const Bin& f : finer.impl_->bins) {
    const Eigen::Vector3f s = f.sum * (inv / f.n);
    if (!(s.cwiseAbs().maxCoeff() < kMaxCellIndex - 1)) continue;
    const std::uint64_t key = PackCell(FloorInt(s.x()), FloorInt(s.y()), FloorInt(s.z()));
    const std::uint32_t bin = im.bin_index.FindOrInsert(key, static_cast<std::uint32_t>(im.bins.size()));
    if (bin == im.bins.size()) im.bins.emplace_back().key = key;
    Bin& b = im.bins[bin];
    b.sum += f.sum;
    b.n += f.n;
    for (int k = 0; k < 3; ++k) b.rgb[k] += f.rgb[k];
  }
  im.UpdateFromBins(options_);
}

void VoxelMap::Impl::UpdateFromBins(const VoxelMapOptions& options) {
  const float cap = static_cast<float>(options.max_count);
  auto update = [&](Cell& c, const Bin& b) {
    // Saturate: keep the mean, make room for the new evidence (at most `cap` points' worth).
    const float room = std::max(cap - b.n, 0.0f);
    if (c.n > room) {
      const float k = room / c.n;
      c.sum *= k;
      for (auto& v : c.rgb) v *= k;
      c.n = room;
    }
    const float take = b.n > cap ? cap / b.n : 1.0f;  // a bin alone above the cap: scaled down
    c.sum += b.sum * take;
    c.n += b.n * take;
    for (int k = 0; k < 3; ++k) c.rgb[k] += b.rgb[k] * take;
    if (c.hits < options.max_count) ++c.hits;
  };
  // 1. Voxels already in the map (most of them once a room has been seen): each bin has its
  // own voxel, so the bins are updated in parallel with read-only lookups. The map's voxels
  // are spread over megabytes: two prefetch stages, the index slot 16 bins ahead, then (its
  // slot now cached) the voxel 8 bins ahead.
  const int nb = static_cast<int>(bins.size());
  is_new.assign(bins.size(), 0);
  ParallelFor(nb, 0, [&](int begin, int end) {
    for (int bi = begin; bi < end; ++bi) {
      if (bi + 16 < end) index.Prefetch(bins[bi + 16].key);
      if (bi + 8 < end) {
        const std::uint32_t ahead = index.Find(bins[bi + 8].key);
        if (ahead != CellMap::kNone) __builtin_prefetch(&cells[ahead], 1);
      }
      const std::uint32_t id = index.Find(bins[bi].key);
      if (id == CellMap::kNone) {
        is_new[bi] = 1;
      } else {
        update(cells[id], bins[bi]);
      }
    }
  }, 4096);
  // 2. New voxels, in bin order (deterministic ids for any thread count).
  for (int bi = 0; bi < nb; ++bi) {
    if (!is_new[bi]) continue;
    const std::uint32_t id = index.FindOrInsert(bins[bi].key, static_cast<std::uint32_t>(cells.size()));
    if (id == cells.size()) {
      cells.emplace_back();
      cells.back().key = bins[bi].key;
    }
    update(cells[id], bins[bi]);
  }
}

void PoolDepth(const cv::Mat& depth, const cv::Mat& mask, int w, PooledDepth& out) {
  if (depth.type() != CV_32FC1) throw InputError("depth", "must be CV_32F metres");
  if (!mask.empty() && (mask.size() != depth.size() || mask.type() != CV_8UC1)) {
    throw InputError("mask", "must be 8-bit single channel with the depth map's size");
  }
  if (w < 1) throw OptionsError("depth pooling window must be >= 1");
  out.window = w;
  const int pw = depth.cols / w, ph = depth.rows / w;
  out.nearest.create(ph, pw, CV_32F);
  ParallelFor(ph, 0, [&](int begin, int end) {
    for (int by = begin; by < end; ++by) {
      float* o = out.nearest.ptr<float>(by);
      for (int bx = 0; bx < pw; ++bx) o[bx] = std::numeric_limits<float>::infinity();
      for (int y = by * w; y < (by + 1) * w; ++y) {
        const float* d = depth.ptr<float>(y);
        const std::uint8_t* m = mask.empty() ? nullptr : mask.ptr<std::uint8_t>(y);
        for (int bx = 0; bx < pw; ++bx) {
          float lo = o[bx];
          for (int x = bx * w; x < (bx + 1) * w; ++x) {
            const float z = (m && m[x] == 0) || !(d[x] > 0) || !std::isfinite(d[x]) ? 0.0f : d[x];
            lo = std::min(lo, z);
          }
          o[bx] = lo;
        }
      }
    }
  }, 8);
}

std::size_t VoxelMap::CarveFreeSpace(const cv::Mat& depth, const PinholeCamera& camera,
                                     const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask) {
  PooledDepth pooled;
  PoolDepth(depth, mask, options_.free_window, pooled);
  return CarveFreeSpace(pooled, camera, world_from_camera);
}

std::size_t VoxelMap::CarveFreeSpace(const PooledDepth& pooled, const PinholeCamera& camera,
                                     const Eigen::Isometry3d& world_from_camera) {
  // The test uses the depth pooled into blocks keeping the *nearest* sample (0 when any
  // sample is missing or masked): a voxel is seen free only when every ray near its
  // pixel passes well behind it. Per-pixel tests removed voxels at depth edges (a
  // foreground border seen past by the neighbouring background pixel) only to re-add
  // them next frame; the blocks also sample the rays sparsely.
  Impl& im = *impl_;
  const int w = pooled.window;
  const int pw = pooled.nearest.cols, ph = pooled.nearest.rows;
  if (pw == 0 || ph == 0) return 0;
  const Eigen::Isometry3f cam_from_world = world_from_camera.inverse().cast<float>();
  const Eigen::Matrix3f R = cam_from_world.linear();
  const Eigen::Vector3f t = cam_from_world.translation();
  const float fx = static_cast<float>(camera.fx / w), fy = static_cast<float>(camera.fy / w);
  // Pixel centres at integer coordinates: pixel u lies in block floor((u + 0.5) / w).
  const float cx = static_cast<float>((camera.cx + 0.5) / w), cy = static_cast<float>((camera.cy + 0.5) / w);
  const float margin = static_cast<float>(options_.free_margin);
  const float sigmas = static_cast<float>(options_.noise_sigmas);
  const int n = static_cast<int>(im.cells.size());
  std::vector<std::uint8_t> remove(n, 0);
  ParallelFor(n, 0, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      Cell& c = im.cells[i];
      const Eigen::Vector3f p = R * (c.sum * (1.0f / c.n)) + t;
      if (!(p.z() > 0)) continue;
      const float inv_z = 1.0f / p.z();
      const float fu = fx * p.x() * inv_z + cx, fv = fy * p.y() * inv_z + cy;
      if (!(fu >= 0 && fv >= 0 && fu < pw && fv < ph)) continue;
      const float d = pooled.nearest.ptr<float>(static_cast<int>(fv))[static_cast<int>(fu)];
      if (!(d > 0)) continue;  // no depth, or masked
      const float zq = p.z() - 0.4f;
      const float sigma = 0.0012f + 0.0019f * zq * zq;
      if (d > p.z() + std::max(margin, sigmas * sigma)) {  // the camera sees past this voxel: free now
        if (c.misses < options_.max_count) ++c.misses;
        if (c.misses >= options_.min_misses && c.misses > options_.miss_ratio * c.hits) remove[i] = 1;
      }
    }
  }, 4096);
  std::size_t removed = 0;
  for (int i = n - 1; i >= 0; --i) {  // from the back: swapped-in cells were already checked
    if (remove[i]) {
      im.Remove(static_cast<std::uint32_t>(i));
      ++removed;
    }
  }
  return removed;
}

std::size_t VoxelMap::KeepWithin(const Eigen::Vector3f& centre, double radius) {
  Impl& im = *impl_;
  const float r2 = static_cast<float>(radius * radius);
  std::size_t removed = 0;
  for (int i = static_cast<int>(im.cells.size()) - 1; i >= 0; --i) {
    const Cell& c = im.cells[i];
    if ((c.sum / c.n - centre).squaredNorm() > r2) {
      im.Remove(static_cast<std::uint32_t>(i));
      ++removed;
    }
  }
  if (im.cells.capacity() > 2 * im.cells.size() + 1024) im.cells.shrink_to_fit();
  return removed;
}

PointCloud VoxelMap::ToPointCloud() const {
  PointCloud out;
  for (const Cell& c : impl_->cells) {
    if (c.hits < options_.min_hits) continue;
    out.points.push_back(c.sum / c.n);
    out.colors.push_back({static_cast<std::uint8_t>(std::lround(c.rgb[0] / c.n)),
                          static_cast<std::uint8_t>(std::lround(c.rgb[1] / c.n)),
                          static_cast<std::uint8_t>(std::lround(c.rgb[2] / c.n))});
  }
  return out;
}

void LocalGlobalMapOptions::Check() const {
  local.Check();
  global.Check();
  ProblemList problems("local/global map options");
  problems.Require(local_radius > 0, "local_radius must be > 0");
  problems.Require(keyframe_distance > 0 && keyframe_angle_deg > 0, "keyframe thresholds must be > 0");
  problems.Require(max_depth > min_depth && min_depth >= 0, "need 0 <= min_depth < max_depth");
  problems.Require(stride >= 1, "stride must be >= 1");
  problems.ThrowIfAny();
}

LocalGlobalMap::LocalGlobalMap(const LocalGlobalMapOptions& options)
    : options_(options), local_(options.local), global_(options.global) {
  options_.Check();
}

void LocalGlobalMap::AddFrame(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                              const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask) {
  using Clock = std::chrono::steady_clock;
  auto t0 = Clock::now();
  auto lap = [&t0](double& into) {
    const auto t1 = Clock::now();
    into += std::chrono::duration<double>(t1 - t0).count();
    t0 = t1;
  };
  MapTimings& sec = stats_.seconds;
  BackprojectOptions bp;
  bp.min_depth = options_.min_depth;
  bp.max_depth = options_.max_depth;
  bp.stride = options_.stride;
  DepthToCloudInto(depth, color, camera, bp, mask, world_from_camera, frame_points_);
  const cv::Mat* depth_f = &depth;
  if (depth.type() != CV_32F) {
    depth.convertTo(depth_f_, CV_32F, depth.type() == CV_16U ? 1e-3 : 1.0);
    depth_f = &depth_f_;
  }
  lap(sec.backproject);
  if (options_.carve_free_space && stats_.frames > 0) {
    PoolDepth(*depth_f, mask, options_.local.free_window, pooled_);
    stats_.removed_free += local_.CarveFreeSpace(pooled_, camera, world_from_camera);
    lap(sec.carve_local);
    if (options_.global.free_window != options_.local.free_window) {
      PoolDepth(*depth_f, mask, options_.global.free_window, pooled_);
    }
    stats_.removed_free += global_.CarveFreeSpace(pooled_, camera, world_from_camera);
    lap(sec.carve_global);
  }
  local_.Insert(frame_points_.points, frame_points_.colors);
  lap(sec.insert_local);
  global_.InsertBinsOf(local_);
  lap(sec.insert_global);
  ++stats_.frames;
  const Eigen::Isometry3d delta = keyframe_.inverse() * world_from_camera;
  const double angle = Eigen::AngleAxisd(delta.linear()).angle() * 180.0 / M_PI;
  if (stats_.keyframes == 0 || delta.translation().norm() > options_.keyframe_distance ||
      angle > options_.keyframe_angle_deg) {
    keyframe_ = world_from_camera;
    ++stats_.keyframes;
    local_.KeepWithin(keyframe_.translation().cast<float>(), options_.local_radius);
  }
  lap(sec.keyframe);
}

MapStats LocalGlobalMap::stats() const {
  MapStats s = stats_;
  s.local_voxels = local_.size();
  s.global_voxels = global_.size();
  s.memory_bytes = local_.MemoryBytes() + global_.MemoryBytes();
  return s;
}

}  // namespace vitrine::cloud
