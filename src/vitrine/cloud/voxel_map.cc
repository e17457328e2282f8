#include "vitrine/cloud/voxel_map.h"

#include <bit>
#include <chrono>
#include <cmath>
#include <limits>

#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {
namespace {

// floor() for |x| < 2^31 without a libm call (no SSE4.1 rounding in the baseline build).
inline int FloorInt(float x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<float>(i) > x);
}

// Voxels are grouped in blocks of 4 x 4 x 4 that hold their voxels' data side by side:
// a frame's points, in pixel order, need one hash lookup per run of neighbouring pixels,
// and each point then updates its voxel in a block that is already in cache.
constexpr int kBlockShift = 2;
constexpr int kBlockEdge = 1 << kBlockShift;
constexpr int kBlockMask = kBlockEdge - 1;
constexpr int kBlockVoxels = 1 << (3 * kBlockShift);
static_assert(kBlockVoxels == 64, "one 64-bit occupancy mask per block");

struct Voxel {  // 32 bytes: two per cache line
  Eigen::Vector3f sum;         // sum of positions (divided by `n`)
  float n;                     // points summed (saturates, see Insert)
  std::array<float, 3> rgb;    // sum of colours
  std::uint16_t hits, misses;  // frames that saw a point in / through the voxel
};
static_assert(sizeof(Voxel) == 32);

struct Block {
  std::uint64_t used = 0;      // bit per voxel in use
  std::uint64_t hit_now = 0;   // bit per voxel that already has its hit of frame `frame`
  std::uint32_t frame = 0;
  Eigen::Vector3i origin;      // voxel coordinates of voxel 0
  std::array<Voxel, kBlockVoxels> voxel;
};

inline int SlotOf(int x, int y, int z) {
  return (x & kBlockMask) | ((y & kBlockMask) << kBlockShift) | ((z & kBlockMask) << (2 * kBlockShift));
}

// The bounding box of a block's used cells, in voxels from the block's origin: lo
// inclusive, hi exclusive.
struct CellBox {
  Eigen::Vector3i lo, hi;
};
inline CellBox UsedCellBox(std::uint64_t used) {
  static_assert(kBlockShift == 2);
  unsigned zbits = 0, yx = 0;
  for (int z = 0; z < 4; ++z) {
    const auto slice = static_cast<unsigned>((used >> (16 * z)) & 0xFFFF);
    zbits |= (slice != 0) << z;
    yx |= slice;
  }
  unsigned ybits = 0, xbits = 0;
  for (int y = 0; y < 4; ++y) {
    const unsigned row = (yx >> (4 * y)) & 0xF;
    ybits |= (row != 0) << y;
    xbits |= row;
  }
  auto lo = [](unsigned bits) { return std::countr_zero(bits); };
  auto hi = [](unsigned bits) { return 32 - std::countl_zero(bits); };
  return {{lo(xbits), lo(ybits), lo(zbits)}, {hi(xbits), hi(ybits), hi(zbits)}};
}

// Blocks in fixed pages: growing never moves (copies) the blocks already there, and a
// page's memory is only touched as its blocks fill.
class BlockStore {
 public:
  static constexpr std::size_t kPage = 64;
  Block& operator[](std::size_t i) { return pages_[i / kPage][i % kPage]; }
  const Block& operator[](std::size_t i) const { return pages_[i / kPage][i % kPage]; }
  std::size_t size() const { return size_; }
  std::size_t MemoryBytes() const { return pages_.size() * kPage * sizeof(Block) + pages_.capacity() * sizeof(void*); }
  Block& Append() {
    if (size_ == pages_.size() * kPage) pages_.push_back(std::make_unique<Block[]>(kPage));
    return (*this)[size_++];
  }

 private:
  std::vector<std::unique_ptr<Block[]>> pages_;
  std::size_t size_ = 0;
};

}  // namespace

struct VoxelMap::Impl {
  CellMap block_index{256};  // block key -> index into `blocks`
  BlockStore blocks;
  std::vector<std::uint32_t> free_blocks;  // emptied blocks, reused first
  std::size_t voxels = 0;
  std::uint32_t frame = 0;

  // The id of the block holding voxel (x, y, z), created when missing.
  std::uint32_t BlockFor(int x, int y, int z) {
    const int bx = x >> kBlockShift, by = y >> kBlockShift, bz = z >> kBlockShift;
    const std::uint32_t next = free_blocks.empty() ? static_cast<std::uint32_t>(blocks.size()) : free_blocks.back();
    const std::uint32_t id = block_index.FindOrInsert(PackCell(bx, by, bz), next);
    if (id == next) {
      if (free_blocks.empty()) {
        blocks.Append();
      } else {
        free_blocks.pop_back();
      }
      Block& b = blocks[id];
      b.used = 0;
      b.hit_now = 0;
      b.frame = 0;
      b.origin = {bx * kBlockEdge, by * kBlockEdge, bz * kBlockEdge};
    }
    return id;
  }

  void RemoveVoxel(std::uint32_t block_id, int slot) {
    Block& b = blocks[block_id];
    b.used &= ~(1ull << slot);
    --voxels;
    if (b.used == 0) {  // an empty block is dropped: memory follows the map
      block_index.Erase(PackCell(b.origin.x() >> kBlockShift, b.origin.y() >> kBlockShift, b.origin.z() >> kBlockShift));
      free_blocks.push_back(block_id);
    }
  }

  // Calls fn(block_id, slot, voxel) for every voxel, in block order.
  template <typename Fn>
  void ForEachVoxel(Fn&& fn) {
    for (std::uint32_t b = 0; b < blocks.size(); ++b) {
      for (std::uint64_t m = blocks[b].used; m != 0; m &= m - 1) {
        const int slot = std::countr_zero(m);
        fn(b, slot, blocks[b].voxel[slot]);
      }
    }
  }

  // After a large removal (KeepWithin), the used blocks are packed densely again so that
  // the memory of the dropped ones is given back.
  void CompactBlocks() {
    if (blocks.size() < 256 || free_blocks.size() * 2 < blocks.size()) return;
    BlockStore kept;
    CellMap index(blocks.size() - free_blocks.size());
    for (std::uint32_t i = 0; i < blocks.size(); ++i) {
      const Block& b = blocks[i];
      if (b.used == 0) continue;
      const auto id = static_cast<std::uint32_t>(kept.size());
      kept.Append() = b;
      index.FindOrInsert(PackCell(b.origin.x() >> kBlockShift, b.origin.y() >> kBlockShift, b.origin.z() >> kBlockShift), id);
    }
    blocks = std::move(kept);
    block_index = std::move(index);
    free_blocks.clear();
    free_blocks.shrink_to_fit();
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

std::size_t VoxelMap::size() const { return impl_->voxels; }
std::size_t VoxelMap::MemoryBytes() const {
  return impl_->blocks.MemoryBytes() + impl_->block_index.MemoryBytes() +
         impl_->free_blocks.capacity() * sizeof(std::uint32_t);
}

void VoxelMap::Insert(const std::vector<Eigen::Vector3f>& points, const std::vector<Rgb>& colors) {
  if (!colors.empty() && colors.size() != points.size()) throw InputError("map insert", "colour count differs from point count");
  const float inv = static_cast<float>(1.0 / options_.voxel_size);
  const float cap = static_cast<float>(options_.max_count);
  const auto max_count = static_cast<std::uint16_t>(options_.max_count);
  Impl& im = *impl_;
  const std::uint32_t frame = ++im.frame;
  // In chunks: first each point's block and slot are found (one hash lookup per run of
  // points in one block); then the voxels are updated, each prefetched a few dozen points
  // ahead. A frame touches megabytes of map, so the loads overlap instead of stalling.
  // Consecutive points of one voxel (neighbouring pixels) are summed before it is touched.
  constexpr std::size_t kChunk = 1024;
  Block* block_of[kChunk];  // nullptr: point skipped (blocks never move during an insert)
  std::uint8_t slot_of[kChunk];
  Eigen::Vector3i last_block(kMaxCellIndex, kMaxCellIndex, kMaxCellIndex);
  Block* block = nullptr;
  const bool with_color = !colors.empty();
  for (std::size_t c0 = 0; c0 < points.size(); c0 += kChunk) {
    const std::size_t c1 = std::min(points.size(), c0 + kChunk);
    for (std::size_t i = c0; i < c1; ++i) {
      const Eigen::Vector3f s = points[i] * inv;
      if (!(s.cwiseAbs().maxCoeff() < kMaxCellIndex - 1)) {  // non-finite or off the grid
        block_of[i - c0] = nullptr;
        continue;
      }
      const int x = FloorInt(s.x()), y = FloorInt(s.y()), z = FloorInt(s.z());
      const Eigen::Vector3i bc(x >> kBlockShift, y >> kBlockShift, z >> kBlockShift);
      if (bc != last_block) {
        last_block = bc;
        block = &im.blocks[im.BlockFor(x, y, z)];
        __builtin_prefetch(&block->used, 1);
      }
      const int slot = SlotOf(x, y, z);
      block_of[i - c0] = block;
      slot_of[i - c0] = static_cast<std::uint8_t>(slot);
      __builtin_prefetch(&block->voxel[slot], 1);
    }
    for (std::size_t i = c0; i < c1;) {
      Block* const bp = block_of[i - c0];
      if (bp == nullptr) {
        ++i;
        continue;
      }
      const int slot = slot_of[i - c0];
      // The run of points in this voxel.
      Eigen::Vector3f sum = points[i];
      std::array<float, 3> rgb{0, 0, 0};
      if (with_color) rgb = {static_cast<float>(colors[i].r), static_cast<float>(colors[i].g), static_cast<float>(colors[i].b)};
      float count = 1;
      std::size_t j = i + 1;
      for (; j < c1 && block_of[j - c0] == bp && slot_of[j - c0] == slot; ++j) {
        sum += points[j];
        count += 1;
        if (with_color) {
          rgb[0] += colors[j].r;
          rgb[1] += colors[j].g;
          rgb[2] += colors[j].b;
        }
      }
      i = j;
      Block& b = *bp;
      Voxel& v = b.voxel[slot];
      const std::uint64_t bit = 1ull << slot;
      if (!(b.used & bit)) {
        b.used |= bit;
        v = Voxel{Eigen::Vector3f::Zero(), 0, {0, 0, 0}, 0, 0};
        ++im.voxels;
      }
      if (b.frame != frame) {
        b.frame = frame;
        b.hit_now = 0;
      }
      if (!(b.hit_now & bit)) {  // the voxel's first points of this frame
        b.hit_now |= bit;
        if (v.hits < max_count) ++v.hits;  // one hit per frame
        // A running mean over at most `cap` points of earlier frames: old evidence fades, so
        // the map can change. (Once per frame, not per point: no division on the point path.)
        if (v.n > cap) {
          const float k = cap / v.n;
          v.sum *= k;
          for (auto& c : v.rgb) c *= k;
          v.n = cap;
        }
      }
      v.sum += sum;
      v.n += count;
      for (int k = 0; k < 3; ++k) v.rgb[k] += rgb[k];
    }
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
  // Blocks wholly outside the view frustum are skipped without touching their voxels
  // (most of a room map lies outside any one view). Side planes through the camera
  // centre, inward unit normals: u >= 0, u < pw, v >= 0, v < ph.
  const float W = static_cast<float>(pw), H = static_cast<float>(ph);
  const std::array<Eigen::Vector3f, 4> planes = {Eigen::Vector3f(fx, 0, cx).normalized(), Eigen::Vector3f(-fx, 0, W - cx).normalized(),
                                                 Eigen::Vector3f(0, fy, cy).normalized(), Eigen::Vector3f(0, -fy, H - cy).normalized()};
  const float vs = static_cast<float>(options_.voxel_size);
  const float block_radius = vs * kBlockEdge * 0.8661f;  // half the block's diagonal, rounded up
  const int nb = static_cast<int>(im.blocks.size());
  std::vector<std::uint64_t> remove(nb, 0);  // per block: voxels to remove
  ParallelFor(nb, 0, [&](int begin, int end) {
    for (int bi = begin; bi < end; ++bi) {
      Block& b = im.blocks[bi];
      if (b.used == 0) continue;
      // Voxel centroids lie inside their voxels, so inside the block's bounding sphere.
      const Eigen::Vector3f centre = R * ((b.origin.cast<float>() + Eigen::Vector3f::Constant(kBlockEdge * 0.5f)) * vs) + t;
      if (centre.z() < -block_radius) continue;
      bool outside = false;
      for (const auto& n : planes) outside |= n.dot(centre) < -block_radius;
      if (outside) continue;
      // No voxel of the block can be seen through when no depth in the footprint of its
      // used cells lies beyond their nearest point by the margin: true of every block on
      // the observed surface, which is most of a static map. (Centroids lie in their
      // cells; the box of the used cells projects inside its corners' bounding rectangle.)
      const CellBox box = UsedCellBox(b.used);
      const Eigen::Vector3f c0 = R * ((b.origin + box.lo).cast<float>() * vs) + t;
      const Eigen::Vector3f ex = R.col(0) * (vs * static_cast<float>(box.hi.x() - box.lo.x())),
                            ey = R.col(1) * (vs * static_cast<float>(box.hi.y() - box.lo.y())),
                            ez = R.col(2) * (vs * static_cast<float>(box.hi.z() - box.lo.z()));
      float zmin = std::numeric_limits<float>::infinity();
      float umin = zmin, vmin = zmin, umax = -zmin, vmax = -zmin;
      for (int k = 0; k < 8; ++k) {
        const Eigen::Vector3f q = c0 + ((k & 1) ? ex : Eigen::Vector3f::Zero()) + ((k & 2) ? ey : Eigen::Vector3f::Zero()) +
                                  ((k & 4) ? ez : Eigen::Vector3f::Zero());
        zmin = std::min(zmin, q.z());
        const float iz = 1.0f / q.z();
        umin = std::min(umin, q.x() * iz), umax = std::max(umax, q.x() * iz);
        vmin = std::min(vmin, q.y() * iz), vmax = std::max(vmax, q.y() * iz);
      }
      if (zmin > 0.05f) {
        const int u0 = std::max(0, static_cast<int>(std::floor(fx * umin + cx)));
        const int u1 = std::min(pw - 1, static_cast<int>(std::floor(fx * umax + cx)));
        const int v0 = std::max(0, static_cast<int>(std::floor(fy * vmin + cy)));
        const int v1 = std::min(ph - 1, static_cast<int>(std::floor(fy * vmax + cy)));
        if (u0 > u1 || v0 > v1) continue;  // outside the image
        if ((u1 - u0 + 1) * (v1 - v0 + 1) <= 64) {
          float far = 0;
          for (int v = v0; v <= v1; ++v) {
            const float* row = pooled.nearest.ptr<float>(v);
            for (int u = u0; u <= u1; ++u) far = std::max(far, row[u]);
          }
          if (far <= zmin + margin) continue;
        }
      }
      for (std::uint64_t m = b.used; m != 0; m &= m - 1) {
        const int slot = std::countr_zero(m);
        Voxel& c = b.voxel[slot];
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
          if (c.misses >= options_.min_misses && c.misses > options_.miss_ratio * c.hits) remove[bi] |= 1ull << slot;
        }
      }
    }
  }, 512);
  std::size_t removed = 0;
  for (int bi = 0; bi < nb; ++bi) {
    for (std::uint64_t m = remove[bi]; m != 0; m &= m - 1) {
      im.RemoveVoxel(static_cast<std::uint32_t>(bi), std::countr_zero(m));
      ++removed;
    }
  }
  return removed;
}

std::size_t VoxelMap::KeepWithin(const Eigen::Vector3f& centre, double radius) {
  Impl& im = *impl_;
  const float r2 = static_cast<float>(radius * radius);
  std::size_t removed = 0;
  im.ForEachVoxel([&](std::uint32_t b, int slot, const Voxel& v) {
    if ((v.sum / v.n - centre).squaredNorm() > r2) {
      im.RemoveVoxel(b, slot);
      ++removed;
    }
  });
  im.CompactBlocks();
  return removed;
}

PointCloud VoxelMap::ToPointCloud() const {
  PointCloud out;
  impl_->ForEachVoxel([&](std::uint32_t, int, const Voxel& v) {
    if (v.hits < options_.min_hits) return;
    out.points.push_back(v.sum / v.n);
    out.colors.push_back({static_cast<std::uint8_t>(std::lround(v.rgb[0] / v.n)),
                          static_cast<std::uint8_t>(std::lround(v.rgb[1] / v.n)),
                          static_cast<std::uint8_t>(std::lround(v.rgb[2] / v.n))});
  });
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
  // The two maps are independent: each is updated by its own thread.
  ParallelFor(2, 2, [&](int begin, int end) {
    for (int k = begin; k < end; ++k) {
      const auto start = Clock::now();
      (k == 0 ? local_ : global_).Insert(frame_points_.points, frame_points_.colors);
      (k == 0 ? sec.insert_local : sec.insert_global) += std::chrono::duration<double>(Clock::now() - start).count();
    }
  });
  lap(sec.insert);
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
