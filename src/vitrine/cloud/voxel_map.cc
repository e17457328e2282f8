#include "vitrine/cloud/voxel_map.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include <opencv2/imgproc.hpp>

#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/simd4.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {
namespace {

using simd::AllSet;
using simd::F4;
using simd::FloorI4;
using simd::I4;
using simd::LaneBits;
using simd::LaneMax;
using simd::LaneMin;
using simd::Max;
using simd::Min;
using simd::Select;
constexpr F4 kLaneX = {0.0f, 1.0f, 2.0f, 3.0f};
constexpr I4 kLaneBit = {1, 2, 4, 8};
constexpr I4 kLaneIndex = {0, 1, 2, 3};

// Voxels are grouped in blocks of 4 x 4 x 4 that hold their voxels' data side by side:
// a frame's points, in pixel order, need one hash lookup per run of neighbouring pixels,
// and each point then updates its voxel in a block that is already in cache.
constexpr int kBlockShift = 2;
constexpr int kBlockEdge = 1 << kBlockShift;
constexpr int kBlockMask = kBlockEdge - 1;
constexpr int kBlockVoxels = 1 << (3 * kBlockShift);
static_assert(kBlockVoxels == 64, "one 64-bit occupancy mask per block");

// 16 bytes, four per cache line: a frame's update and free-space test touch ~10^5
// voxels spread over the map, and the lines they load were the cost.
struct Voxel {
  static constexpr float kUnit = 65536.0f;  // mean position, in 1/kUnit of the voxel edge
  std::array<std::uint16_t, 3> mean;  // centroid within the voxel (running mean)
  std::uint16_t n;                    // points the means stand for (capped, see InsertPart)
  std::array<std::uint16_t, 3> rgb;   // mean colour, 8.8 fixed point
  std::uint8_t hits, misses;          // frames that saw a point in / through the voxel
};
static_assert(sizeof(Voxel) == 16);

// Folds a run into a voxel's means: lane k (mean x, y, z, -, r, g, b, -) becomes
// round((old_k * w + add_k) / total), with the run's sums `add` already in the lanes'
// units; lanes 3 and 7 get n and hits/misses. SSE2 (the x86-64 baseline) does the eight
// lanes at once; the scalar path (other architectures) does the same arithmetic.
inline void BlendVoxel(Voxel& v, F4 add_mean, F4 add_rgb, float w, float inv_total,
                       std::uint16_t n, std::uint8_t hits) {
#if defined(__SSE2__)
  const __m128i raw = _mm_loadu_si128(reinterpret_cast<const __m128i*>(&v));
  const __m128i zero = _mm_setzero_si128();
  const __m128 wv = _mm_set1_ps(w), inv = _mm_set1_ps(inv_total), half = _mm_set1_ps(0.5f);
  const __m128 top = _mm_set1_ps(65535.0f);
  auto blend = [&](__m128i old_u16, __m128 add) {
    const __m128 old = _mm_cvtepi32_ps(old_u16);
    __m128 t = _mm_add_ps(_mm_mul_ps(old, wv), add);
    t = _mm_add_ps(_mm_mul_ps(t, inv), half);
    t = _mm_min_ps(_mm_max_ps(t, _mm_setzero_ps()), top);
    return _mm_sub_epi32(_mm_cvttps_epi32(t), _mm_set1_epi32(32768));  // biased for the signed pack
  };
  // (Built in registers: a vector load of values just stored one by one stalls.)
  const __m128i lo = blend(_mm_unpacklo_epi16(raw, zero), reinterpret_cast<__m128>(add_mean));  // (lane 3 replaced below)
  const __m128i hi = blend(_mm_unpackhi_epi16(raw, zero), reinterpret_cast<__m128>(add_rgb));
  __m128i out = _mm_xor_si128(_mm_packs_epi32(lo, hi), _mm_set1_epi16(static_cast<short>(0x8000)));
  out = _mm_insert_epi16(out, n, 3);
  out = _mm_insert_epi16(out, hits | (v.misses << 8), 7);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(&v), out);
#else
  auto one = [&](std::uint16_t old, float a) {
    float t = static_cast<float>(old) * w + a;
    t = t * inv_total + 0.5f;
    return static_cast<std::uint16_t>(std::min(std::max(t, 0.0f), 65535.0f));
  };
  for (int k = 0; k < 3; ++k) {
    v.mean[k] = one(v.mean[k], add_mean[k]);
    v.rgb[k] = one(v.rgb[k], add_rgb[k]);
  }
  v.n = n;
  v.hits = hits;
#endif
}

// A block's bookkeeping, apart from its voxels: the headers lie side by side, so the
// free-space test's pass over all blocks (frustum, footprint) streams through them
// instead of touching one scattered cache line per block.
struct BlockHeader {  // 32 bytes
  std::uint64_t used = 0;      // bit per voxel in use
  std::uint64_t hit_now = 0;   // bit per voxel that already has its hit of frame `frame`
  std::uint32_t frame = 0;
  Eigen::Vector3i origin{0, 0, 0};  // voxel coordinates of voxel 0
};
struct BlockVoxels {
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

// Block headers in one array, voxels in fixed pages: growing never moves (copies) the
// voxels already there, and a page's memory is only touched as its blocks fill.
class BlockStore {
 public:
  static constexpr std::size_t kPage = 64;
  BlockHeader& header(std::size_t i) { return headers_[i]; }
  const BlockHeader& header(std::size_t i) const { return headers_[i]; }
  Voxel* voxels(std::size_t i) { return pages_[i / kPage][i % kPage].voxel.data(); }
  const Voxel* voxels(std::size_t i) const { return pages_[i / kPage][i % kPage].voxel.data(); }
  std::size_t size() const { return headers_.size(); }
  std::size_t MemoryBytes() const {
    return headers_.capacity() * sizeof(BlockHeader) + pages_.size() * kPage * sizeof(BlockVoxels) +
           pages_.capacity() * sizeof(void*);
  }
  // Raw pointers for the hot loops (values captured by them cannot be aliased by their
  // stores, unlike members reached through the store); valid until the store grows.
  struct View {
    BlockHeader* headers;
    const std::unique_ptr<BlockVoxels[]>* pages;
    BlockHeader& header(std::size_t i) const { return headers[i]; }
    Voxel* voxels(std::size_t i) const { return pages[i / kPage][i % kPage].voxel.data(); }
  };
  View view() { return {headers_.data(), pages_.data()}; }
  // A new block (header reset); returns its index.
  std::uint32_t Append() {
    if (headers_.size() == pages_.size() * kPage) pages_.push_back(std::make_unique_for_overwrite<BlockVoxels[]>(kPage));
    headers_.emplace_back();
    return static_cast<std::uint32_t>(headers_.size() - 1);
  }

 private:
  std::vector<BlockHeader> headers_;
  std::vector<std::unique_ptr<BlockVoxels[]>> pages_;
};

// Finds a voxel's block through a small direct-mapped cache in front of the hash map:
// a frame's runs revisit the same few hundred blocks row after row.
class BlockCache {
 public:
  BlockCache() { key_.fill(kNoKey); }
  template <typename Lookup>
  std::uint32_t Get(I4 cell, Lookup&& lookup) {
    const std::uint64_t key = PackCell(cell[0] >> kBlockShift, cell[1] >> kBlockShift, cell[2] >> kBlockShift);
    const std::size_t i = (key * 0x9E3779B97F4A7C15ull) >> (64 - kBits);
    if (key_[i] != key) {
      key_[i] = key;
      id_[i] = lookup(key);
    }
    return id_[i];
  }

 private:
  static constexpr int kBits = 10;
  static constexpr std::uint64_t kNoKey = ~0ull;  // PackCell never gives it
  std::array<std::uint64_t, 1 << kBits> key_;
  std::array<std::uint32_t, 1 << kBits> id_;
};

}  // namespace

namespace detail {
struct PointRun {
  I4 cell;  // voxel coordinates; lane 3 is 0, after PrepareRuns the voxel's slot in its block
  F4 sum;   // sum of the points; lane 3: their number
  F4 rgb;   // sum of their colours; lane 3 is 0
};

// The runs of a band of rows. First filled by a RunWriter (the last run is the open one);
// then VoxelMap::PrepareRuns sums the runs of each voxel and files them by their block in
// three segments: in the map's half 0, in half 1, missing (made by InsertRuns). Capacity
// is kept from frame to frame.
class RunBuffer {
 public:
  struct Segment {
    PointRun* runs;
    std::uint32_t* blocks;  // each run's block
    std::size_t size;
  };
  void Reset(std::size_t capacity) {
    if (capacity > capacity_) {
      for (int k = 0; k < 2; ++k) {
        data_[k] = std::make_unique_for_overwrite<PointRun[]>(capacity);
        block_[k] = std::make_unique_for_overwrite<std::uint32_t[]>(capacity);
      }
      capacity_ = capacity;
    }
    size_ = 0;
    segment_end_ = {0, 0};
  }
  PointRun* data() { return data_[0].get(); }
  std::uint32_t* block() { return block_[0].get(); }
  std::size_t size() const { return size_; }
  void Resize(std::size_t n) { size_ = n; }
  // Segment k in [0, 3) after PrepareRuns: half 0, half 1, missing block.
  Segment segment(int k) const {
    const std::size_t begin = k == 0 ? 0 : segment_end_[k - 1], end = k == 2 ? size_ : segment_end_[k];
    return {data_[0].get() + begin, block_[0].get() + begin, end - begin};
  }
  void SetSegments(std::size_t end0, std::size_t end1) { segment_end_ = {end0, end1}; }
  // Second arrays of the same capacity, where PrepareRuns sums the runs before filing
  // them back into the first.
  PointRun* spare_data() { return data_[1].get(); }
  std::uint32_t* spare_block() { return block_[1].get(); }

 private:
  std::array<std::unique_ptr<PointRun[]>, 2> data_;
  std::array<std::unique_ptr<std::uint32_t[]>, 2> block_;
  std::size_t capacity_ = 0, size_ = 0;
  std::array<std::size_t, 2> segment_end_{0, 0};
};

// State for PrepareRuns, one per parallel chunk of bands and map: a direct-mapped table
// from voxel to its summed run in the band (emptied through the runs it points to; a voxel
// that loses its slot to another just starts a second run, which InsertPart adds the
// same), and the map's block ids seen in the chunk's bands (valid for the frame: the map
// does not change while the bands run).
class RunMerger {
 public:
  static constexpr int kBits = 13;
  static constexpr std::size_t kSlots = std::size_t{1} << kBits;
  RunMerger() : slot(kSlots, 0) {}
  static std::size_t TableSlot(I4 cell) {
    const std::uint32_t h = static_cast<std::uint32_t>(cell[0]) * 0x8DA6B343u ^ static_cast<std::uint32_t>(cell[1]) * 0xD8163841u ^
                            static_cast<std::uint32_t>(cell[2]) * 0xCB1AB31Fu;
    return h >> (32 - kBits);
  }
  std::vector<std::uint32_t> slot;  // 1 + index of the voxel's run; 0: empty
  BlockCache blocks;
};
}  // namespace detail

namespace {
using detail::PointRun;
using detail::RunBuffer;
using detail::RunMerger;

// Appends points to a run list: consecutive points in one voxel are summed, so the map is
// touched once per run instead of once per point (neighbouring pixels mostly share a
// voxel). Continues the run left open in the list. Branch-free in the run test (which
// goes either way about half the time): each point is added to the open run or starts
// the next one, and the run is stored every time.
class RunWriter {
 public:
  RunWriter(RunBuffer& out, float inv_voxel)
      : out_(out), base_(out.data()), last_(static_cast<std::ptrdiff_t>(out.size()) - 1),
        run_(last_ >= 0 ? base_[last_] : PointRun{I4{kMaxCellIndex, 0, 0, 0}, F4{}, F4{}}),  // no point is in that cell
        scale_{inv_voxel, inv_voxel, inv_voxel, 0.0f} {}
  ~RunWriter() { out_.Resize(static_cast<std::size_t>(last_ + 1)); }
  RunWriter(const RunWriter&) = delete;
  RunWriter& operator=(const RunWriter&) = delete;

  // p = (x, y, z, 1), colour = (r, g, b, 0).
  void Add(F4 p, F4 colour) {
    constexpr float kLimit = kMaxCellIndex - 1;
    const F4 s = p * scale_;
    const I4 no_sign = {0x7FFFFFFF, 0x7FFFFFFF, 0x7FFFFFFF, 0x7FFFFFFF};
    if (!AllSet(reinterpret_cast<F4>(reinterpret_cast<I4>(s) & no_sign) < kLimit)) return;  // non-finite, off the grid
    const I4 cell = FloorI4(s);
    const bool same = AllSet(cell == run_.cell);
    last_ += !same;
    const I4 go_on = I4{} - static_cast<std::int32_t>(same);  // all ones when the run goes on
    run_.cell = cell;
    run_.sum = Select(go_on, run_.sum) + p;
    run_.rgb = Select(go_on, run_.rgb) + colour;
    base_[last_] = run_;
  }

 private:
  RunBuffer& out_;
  PointRun* const base_;
  std::ptrdiff_t last_;
  PointRun run_;
  const F4 scale_;
};

// The half of the blocks a block belongs to (see InsertPart): every 4 blocks alternate,
// so headers sharing a cache line share the half.
inline int HalfOf(std::uint32_t block) { return static_cast<int>((block >> 2) & 1); }

}  // namespace

struct VoxelMap::Impl {
  std::size_t max_blocks = 0;
  double voxel_size = 0;
  CellMap block_index{256};  // block key -> index into `blocks`
  BlockStore blocks;
  std::vector<std::uint32_t> free_blocks;  // emptied blocks, reused first
  std::size_t voxels = 0;
  std::uint32_t frame = 0;

  // The id of the block with key `key` (PackCell of block coordinates), created when missing.
  std::uint32_t BlockFor(std::uint64_t key) {
    const std::uint32_t next = free_blocks.empty() ? static_cast<std::uint32_t>(blocks.size()) : free_blocks.back();
    const std::uint32_t id = block_index.FindOrInsert(key, next);
    if (id == next) {
      if (free_blocks.empty()) {
        if (blocks.size() >= max_blocks) {
          block_index.Erase(key);
          throw OptionsError(fmt::format("voxel map of {:.3g} m voxels: more than max_blocks = {} blocks of 4^3 voxels "
                                         "(~{:.1f} GiB) needed: the voxel is too small for the scene",
                                         voxel_size, max_blocks, max_blocks * 1024.0 / (1 << 30)));
        }
        blocks.Append();
      } else {
        free_blocks.pop_back();
      }
      BlockHeader& b = blocks.header(id);
      b = BlockHeader{};
      b.origin = UnpackCell(key) * kBlockEdge;
    }
    return id;
  }

  void RemoveVoxel(std::uint32_t block_id, int slot) {
    BlockHeader& b = blocks.header(block_id);
    b.used &= ~(1ull << slot);
    --voxels;
    if (b.used == 0) {  // an empty block is dropped: memory follows the map
      block_index.Erase(KeyOf(b));
      free_blocks.push_back(block_id);
    }
  }
  // A voxel's centroid in world coordinates.
  static Eigen::Vector3f Centroid(const Eigen::Vector3i& origin, int slot, const Voxel& v, float voxel_size) {
    const Eigen::Vector3i cell = origin + Eigen::Vector3i(slot & kBlockMask, (slot >> kBlockShift) & kBlockMask, slot >> (2 * kBlockShift));
    return (cell.cast<float>() + Eigen::Vector3f(v.mean[0], v.mean[1], v.mean[2]) * (1.0f / Voxel::kUnit)) * voxel_size;
  }
  static std::uint64_t KeyOf(const BlockHeader& b) {
    return PackCell(b.origin.x() >> kBlockShift, b.origin.y() >> kBlockShift, b.origin.z() >> kBlockShift);
  }

  // Calls fn(block_id, slot, voxel) for every voxel, in block order.
  template <typename Fn>
  void ForEachVoxel(Fn&& fn) {
    for (std::uint32_t b = 0; b < blocks.size(); ++b) {
      for (std::uint64_t m = blocks.header(b).used; m != 0; m &= m - 1) {
        const int slot = std::countr_zero(m);
        fn(b, slot, blocks.voxels(b)[slot]);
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
      const BlockHeader& b = blocks.header(i);
      if (b.used == 0) continue;
      const std::uint32_t id = kept.Append();
      kept.header(id) = b;
      std::copy_n(blocks.voxels(i), kBlockVoxels, kept.voxels(id));
      index.FindOrInsert(KeyOf(b), id);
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
  problems.Require(max_count >= 1 && max_count <= 255, "max_count must be in [1, 255]");
  problems.Require(miss_ratio > 0, "miss_ratio must be > 0");
  problems.Require(max_blocks >= 1, "max_blocks must be >= 1");
  problems.ThrowIfAny();
}

VoxelMap::VoxelMap(const VoxelMapOptions& options) : options_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
  impl_->max_blocks = options_.max_blocks;
  impl_->voxel_size = options_.voxel_size;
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
  std::vector<RunBuffer> runs(1);
  runs[0].Reset(points.size());
  {  // through the same kernel as frames
    RunWriter writer(runs[0], static_cast<float>(1.0 / options_.voxel_size));
    for (std::size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3f& p = points[i];
      const Rgb c = colors.empty() ? Rgb{} : colors[i];
      writer.Add(F4{p.x(), p.y(), p.z(), 1.0f}, F4{static_cast<float>(c.r), static_cast<float>(c.g), static_cast<float>(c.b), 0.0f});
    }
  }
  RunMerger merger;
  PrepareRuns(runs[0], merger);
  InsertRuns(runs, 0);
}

void VoxelMap::PrepareRuns(RunBuffer& runs, RunMerger& merger) const {
  const Impl& im = *impl_;
  // A voxel of a band is cut into runs by every row it spans (~2 each): summed first.
  // Branch-free (whether a run continues a voxel is a coin toss): each run is added to
  // its voxel's run (found in the table) or starts a new one.
  const PointRun* const raw = runs.data();
  PointRun* const merged = runs.spare_data();
  const std::size_t n_raw = runs.size();
  std::size_t n = 0;
  std::uint32_t* const slot = merger.slot.data();
  for (std::size_t i = 0; i < n_raw; ++i) {
    const PointRun& r = raw[i];
    const std::size_t h = RunMerger::TableSlot(r.cell);
    const std::size_t e = slot[h];
    // Masks, not conditions: written with ?: or &&, the compiler made them branches, which
    // mispredicted on most runs. (Where the slot is empty, j is 0, not n: the load then
    // does not wait on the loop's previous step.)
    const std::size_t filled = 0 - static_cast<std::size_t>(e != 0);
    const std::size_t j = (e - 1) & filled;
    const std::size_t hit = filled & (0 - static_cast<std::size_t>(AllSet(merged[j].cell == r.cell)));
    const std::size_t k = n ^ ((n ^ j) & hit);
    const I4 keep = I4{} + static_cast<std::int32_t>(hit);  // a new run's old content (garbage) is masked out
    PointRun& m = merged[k];
    m.sum = Select(keep, m.sum) + r.sum;
    m.rgb = Select(keep, m.rgb) + r.rgb;
    m.cell = r.cell;
    slot[h] = static_cast<std::uint32_t>(k + 1);
    n += 1 + hit;  // (hit is 0 or all ones)
  }
  for (std::size_t j = 0; j < n; ++j) slot[RunMerger::TableSlot(merged[j].cell)] = 0;
  // Each voxel's block, then the runs in three segments by the block's half (missing
  // last), keeping their order within each.
  std::uint32_t* const ids = runs.spare_block();
  std::array<std::size_t, 3> count{0, 0, 0};
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t id = merger.blocks.Get(merged[i].cell, [&](std::uint64_t key) { return im.block_index.Find(key); });
    ids[i] = id;
    ++count[id == CellMap::kNone ? 2 : HalfOf(id)];
  }
  std::array<std::size_t, 3> next{0, count[0], count[0] + count[1]};
  PointRun* const to = runs.data();
  std::uint32_t* const to_block = runs.block();
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t id = ids[i];
    const std::size_t j = next[id == CellMap::kNone ? 2 : HalfOf(id)]++;
    to[j] = merged[i];
    to[j].cell[3] = SlotOf(merged[i].cell[0], merged[i].cell[1], merged[i].cell[2]);
    to_block[j] = id;
  }
  runs.Resize(n);
  runs.SetSegments(count[0], count[0] + count[1]);
}

void VoxelMap::InsertRuns(std::vector<RunBuffer>& lists, int threads) {
  BeginInsert(lists);
  std::size_t added[2] = {0, 0};
  ParallelFor(2, threads, [&](int begin, int end) {
    for (int part = begin; part < end; ++part) added[part] = InsertPart(lists, part);
  });
  EndInsert(added[0] + added[1]);
}

void VoxelMap::EndInsert(std::size_t added) { impl_->voxels += added; }

void VoxelMap::BeginInsert(std::vector<RunBuffer>& lists) {
  Impl& im = *impl_;
  ++im.frame;
  // Blocks missing from the map (PrepareRuns) are made first, on one thread (after the
  // first frames of a place, few are new).
  BlockCache cache;
  for (RunBuffer& list : lists) {
    const RunBuffer::Segment missing = list.segment(2);
    for (std::size_t i = 0; i < missing.size; ++i) {
      missing.blocks[i] = cache.Get(missing.runs[i].cell, [&](std::uint64_t key) { return im.BlockFor(key); });
    }
  }
}

std::size_t VoxelMap::InsertPart(const std::vector<RunBuffer>& lists, int part) {
  const float cap = static_cast<float>(options_.max_count);
  const int max_count = options_.max_count;
  const float inv_voxel = static_cast<float>(1.0 / options_.voxel_size);
  Impl& im = *impl_;
  const std::uint32_t frame = im.frame;
  // Adds a run to its voxel; returns 1 when the voxel is new. (Captures by value: the
  // voxels' byte stores could alias anything reached through a reference.)
  const BlockStore::View blocks = im.blocks.view();
  auto apply = [blocks, frame, cap, max_count, inv_voxel](const PointRun& run, std::uint32_t id) {
    BlockHeader& b = blocks.header(id);
    const int slot = run.cell[3];
    Voxel& v = blocks.voxels(id)[slot];
    const std::uint64_t bit = 1ull << slot;
    int added = 0;
    if (!(b.used & bit)) {
      b.used |= bit;
      v = Voxel{{0, 0, 0}, 0, {0, 0, 0}, 0, 0};
      added = 1;
    }
    // (Branch-free: whether a run is its block's first of the frame is hard to predict.)
    const std::uint64_t hit_now = b.frame == frame ? b.hit_now : 0;
    b.frame = frame;
    // The voxel's first points of this frame give it its hit (one per frame; branch-free:
    // whether a run is a voxel's first is a coin toss), and its means stand for at most
    // `cap` points of earlier frames: old evidence fades, so the map can change.
    const int first = !(hit_now & bit);
    b.hit_now = hit_now | bit;
    const auto hits = static_cast<std::uint8_t>(v.hits + (first & (v.hits < max_count)));
    const float n_old = static_cast<float>(v.n);
    const float w = n_old - static_cast<float>(first) * std::max(0.0f, n_old - cap);  // (a select would branch)
    const float count = run.sum[3];
    const float total = w + count;
    // The run's sums in the lanes' units: positions relative to the voxel's corner in
    // 1/kUnit of its edge, colours in 1/256.
    const F4 add_mean = (run.sum * inv_voxel - __builtin_convertvector(run.cell, F4) * count) * Voxel::kUnit;
    BlendVoxel(v, add_mean, run.rgb * 256.0f, w, 1.0f / total, static_cast<std::uint16_t>(std::min(total, 65535.0f)), hits);
    return added;
  };
  // The voxels are updated in two halves of the blocks, side by side: each block (and so
  // each voxel) has one owner, which applies its runs in list order, so the map is the
  // same whatever the thread count.
  std::size_t new_voxels = 0;
  for (const RunBuffer& list : lists) {
    const RunBuffer::Segment own = list.segment(part);
    const PointRun* runs = own.runs;
    const std::uint32_t* ids = own.blocks;
    const std::size_t n = own.size;
    constexpr std::size_t kAhead = 16;  // voxels prefetched this many runs ahead
    for (std::size_t i = 0; i < n; ++i) {
      if (i + kAhead < n) {
        const I4 c = runs[i + kAhead].cell;
        __builtin_prefetch(blocks.voxels(ids[i + kAhead]) + c[3], 1);
        __builtin_prefetch(&blocks.header(ids[i + kAhead]), 1);
      }
      new_voxels += apply(runs[i], ids[i]);
    }
  }
  for (const RunBuffer& list : lists) {  // runs of blocks made this frame
    const RunBuffer::Segment made = list.segment(2);
    for (std::size_t i = 0; i < made.size; ++i) {
      if (HalfOf(made.blocks[i]) == part) new_voxels += apply(made.runs[i], made.blocks[i]);
    }
  }
  return new_voxels;
}

namespace {
// Checks PoolDepth's inputs and sizes `out`.
void StartPooling(const cv::Mat& depth, const cv::Mat& mask, int w, PooledDepth& out) {
  if (depth.type() != CV_32FC1) throw InputError("depth", "must be CV_32F metres");
  if (!mask.empty() && (mask.size() != depth.size() || mask.type() != CV_8UC1)) {
    throw InputError("mask", "must be 8-bit single channel with the depth map's size");
  }
  if (w < 1) throw OptionsError("depth pooling window must be >= 1");
  out.window = w;
  const int rows = depth.rows / w, cols = depth.cols / w;
  out.blocks.create(rows, cols, CV_32F);
  out.storage.create(rows, cols + 3, CV_32F);
  out.nearest = out.storage.colRange(0, cols);
}

// The blocks' nearest samples of pooled rows [begin, end) of `out` (sized by StartPooling).
void PoolRows(const cv::Mat& depth, const cv::Mat& mask, int begin, int end, PooledDepth& out) {
  const int w = out.window, pw = out.blocks.cols;
  const int width = pw * w;
  // Per block row: the nearest valid sample of each column over the window's rows, then
  // of each window of columns (unit-stride loops over rows, which the compiler vectorises).
  std::vector<float> column(width);
  float* col = column.data();
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (int by = begin; by < end; ++by) {
    std::fill_n(col, width, kInf);
    for (int y = by * w; y < (by + 1) * w; ++y) {
      const float* d = depth.ptr<float>(y);
      if (mask.empty()) {
        for (int x = 0; x < width; ++x) {
          const float z = (d[x] > 0) & (d[x] < kInf) ? d[x] : 0.0f;  // missing (0, NaN, inf) counts as 0
          col[x] = std::min(col[x], z);
        }
      } else {
        const std::uint8_t* m = mask.ptr<std::uint8_t>(y);
        for (int x = 0; x < width; ++x) {
          const float z = (d[x] > 0) & (d[x] < kInf) & (m[x] != 0) ? d[x] : 0.0f;  // and masked
          col[x] = std::min(col[x], z);
        }
      }
    }
    float* o = out.blocks.ptr<float>(by);
    for (int bx = 0; bx < pw; ++bx) {
      float lo = col[bx * w];
      for (int k = 1; k < w; ++k) lo = std::min(lo, col[bx * w + k]);
      o[bx] = lo;
    }
  }
}

// Each block's sample spread to the nearest over it and its eight neighbours (once every
// row is pooled).
void FinishPooling(PooledDepth& out) {
  if (!out.blocks.empty()) cv::erode(out.blocks, out.nearest, cv::Mat());  // (into the view: same size and type)
}
}  // namespace

void PoolDepth(const cv::Mat& depth, const cv::Mat& mask, int w, PooledDepth& out) {
  StartPooling(depth, mask, w, out);
  ParallelFor(out.blocks.rows, 0, [&](int begin, int end) { PoolRows(depth, mask, begin, end, out); }, 8);
  FinishPooling(out);
}

std::size_t VoxelMap::CarveFreeSpace(const cv::Mat& depth, const PinholeCamera& camera,
                                     const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask, bool after_insert) {
  PooledDepth pooled;
  PoolDepth(depth, mask, options_.free_window, pooled);
  return CarveFreeSpace(pooled, camera, world_from_camera, after_insert);
}

// The free-space test of one frame against one map, in pieces, so that several maps can
// share one parallel loop: Test(begin, end) for disjoint ranges of blocks (side by side),
// then Finish() removes the voxels found free.
//
// The test uses the depth pooled into blocks keeping the *nearest* sample (0 when any
// sample is missing or masked): a voxel is seen free only when every ray near its pixel
// passes well behind it. Per-pixel tests removed voxels at depth edges (a foreground
// border seen past by the neighbouring background pixel) only to re-add them next frame;
// the blocks also sample the rays sparsely.
class VoxelMap::FreeSpaceTest {
 public:
  FreeSpaceTest(VoxelMap& map, const PooledDepth& pooled, const PinholeCamera& camera,
                const Eigen::Isometry3d& world_from_camera, bool after_insert)
      : im_(*map.impl_), pooled_(pooled), after_insert_(after_insert) {
    const VoxelMapOptions& o = map.options_;
    const int w = pooled.window;
    pw_ = pooled.nearest.cols, ph_ = pooled.nearest.rows;
    blocks_ = pw_ == 0 || ph_ == 0 ? 0 : static_cast<int>(im_.blocks.size());
    const Eigen::Isometry3f cam_from_world = world_from_camera.inverse().cast<float>();
    R_ = cam_from_world.linear();
    t_ = cam_from_world.translation();
    fx_ = static_cast<float>(camera.fx / w), fy_ = static_cast<float>(camera.fy / w);
    // Pixel centres at integer coordinates: pixel u lies in block floor((u + 0.5) / w).
    cx_ = static_cast<float>((camera.cx + 0.5) / w), cy_ = static_cast<float>((camera.cy + 0.5) / w);
    margin_ = static_cast<float>(o.free_margin);
    sigmas_ = static_cast<float>(o.noise_sigmas);
    max_count_ = o.max_count, min_misses_ = o.min_misses;
    miss_ratio_ = static_cast<float>(o.miss_ratio);
    // Blocks wholly outside the view frustum are skipped without touching their voxels
    // (most of a room map lies outside any one view). Side planes through the camera
    // centre, inward unit normals: u >= 0, u < pw, v >= 0, v < ph.
    W_ = static_cast<float>(pw_), H_ = static_cast<float>(ph_);
    planes_ = {Eigen::Vector3f(fx_, 0, cx_).normalized(), Eigen::Vector3f(-fx_, 0, W_ - cx_).normalized(),
               Eigen::Vector3f(0, fy_, cy_).normalized(), Eigen::Vector3f(0, -fy_, H_ - cy_).normalized()};
    vs_ = static_cast<float>(o.voxel_size);
    block_radius_ = vs_ * kBlockEdge * 0.8661f;  // half the block's diagonal, rounded up
    half_diagonal_ = vs_ * 0.8661f;                // the same of a voxel
    remove_.assign(blocks_, 0);
    last_insert_ = im_.frame;
  }
  int blocks() const { return blocks_; }
  void Test(int begin, int end);
  std::size_t Finish() {
    std::size_t removed = 0;
    for (int bi = 0; bi < blocks_; ++bi) {
      for (std::uint64_t m = remove_[bi]; m != 0; m &= m - 1) {
        im_.RemoveVoxel(static_cast<std::uint32_t>(bi), std::countr_zero(m));
        ++removed;
      }
    }
    return removed;
  }

 private:
  // The voxels of a block to test: all, or those the last insert did not hit.
  std::uint64_t Candidates(const BlockHeader& b) const {
    return after_insert_ && b.frame == last_insert_ ? b.used & ~b.hit_now : b.used;
  }
  bool MayBeSeenThrough(const BlockHeader& b) const;

  Impl& im_;
  const PooledDepth& pooled_;
  bool after_insert_;
  int pw_, ph_, blocks_;
  Eigen::Matrix3f R_;
  Eigen::Vector3f t_;
  float fx_, fy_, cx_, cy_, margin_, sigmas_, miss_ratio_, W_, H_, vs_, block_radius_, half_diagonal_;
  int max_count_, min_misses_;
  std::array<Eigen::Vector3f, 4> planes_;
  std::vector<std::uint64_t> remove_;  // per block: voxels to remove (each block's word written by one thread)
  std::uint32_t last_insert_;
};

// Is any candidate voxel of the block possibly seen through? (Else the block is skipped
// without touching its voxels.)
bool VoxelMap::FreeSpaceTest::MayBeSeenThrough(const BlockHeader& b) const {
  const std::uint64_t test = Candidates(b);
  if (test == 0) return false;
  const Eigen::Matrix3f& R = R_;
  const float vs = vs_;
  // Voxel centroids lie inside their voxels, so inside the block's bounding sphere.
  const Eigen::Vector3f centre = R * ((b.origin.cast<float>() + Eigen::Vector3f::Constant(kBlockEdge * 0.5f)) * vs) + t_;
  if (centre.z() < -block_radius_) return false;
  bool outside = false;
  for (const auto& n : planes_) outside |= n.dot(centre) < -block_radius_;
  if (outside) return false;
  // No voxel of the block can be seen through when no depth in the footprint of its
  // used cells lies beyond their nearest point by the margin and half a cell's diagonal
  // (Test's least gap): true of every block on the observed surface, which is most of a
  // static map. (The box of the used cells projects inside its corners' bounding rectangle.)
  const CellBox box = UsedCellBox(test);
  const Eigen::Vector3f c0 = R * ((b.origin + box.lo).cast<float>() * vs) + t_;
  const Eigen::Vector3f ex = R.col(0) * (vs * static_cast<float>(box.hi.x() - box.lo.x())),
                        ey = R.col(1) * (vs * static_cast<float>(box.hi.y() - box.lo.y())),
                        ez = R.col(2) * (vs * static_cast<float>(box.hi.z() - box.lo.z()));
  // The box's eight corners, four per vector: c0 + (0|ex) + (0|ey), then those + ez.
  constexpr F4 kHasX = {0, 1, 0, 1}, kHasY = {0, 0, 1, 1};
  const F4 qx = c0.x() + ex.x() * kHasX + ey.x() * kHasY, qy = c0.y() + ex.y() * kHasX + ey.y() * kHasY,
           qz = c0.z() + ex.z() * kHasX + ey.z() * kHasY;
  const F4 qx2 = qx + ez.x(), qy2 = qy + ez.y(), qz2 = qz + ez.z();
  const F4 iz = 1.0f / qz, iz2 = 1.0f / qz2;
  const F4 ua = qx * iz, ub = qx2 * iz2, va = qy * iz, vb = qy2 * iz2;
  const float zmin = LaneMin(Min(qz, qz2));
  const float umin = LaneMin(Min(ua, ub)), umax = LaneMax(Max(ua, ub));
  const float vmin = LaneMin(Min(va, vb)), vmax = LaneMax(Max(va, vb));
  if (zmin > 0.05f) {
    const int u0 = std::max(0, static_cast<int>(std::floor(fx_ * umin + cx_)));
    const int u1 = std::min(pw_ - 1, static_cast<int>(std::floor(fx_ * umax + cx_)));
    const int v0 = std::max(0, static_cast<int>(std::floor(fy_ * vmin + cy_)));
    const int v1 = std::min(ph_ - 1, static_cast<int>(std::floor(fy_ * vmax + cy_)));
    if (u0 > u1 || v0 > v1) return false;  // outside the image
    const int width = u1 - u0 + 1;
    if (width * (v1 - v0 + 1) <= 64) {
      // Four pixels at a time, lanes past the footprint's right edge masked out (they may
      // read up to 3 floats past a row: the rows are padded).
      F4 far = {0.0f, 0.0f, 0.0f, 0.0f};
      for (int v = v0; v <= v1; ++v) {
        const float* row = pooled_.nearest.ptr<float>(v) + u0;
        for (int k = 0; k < width; k += 4) {
          F4 d;
          std::memcpy(&d, row + k, sizeof d);
          far = Max(far, Select(kLaneIndex + k < width, d));
        }
      }
      if (LaneMax(far) <= zmin + margin_ + half_diagonal_) return false;
    }
  }
  return true;
}

void VoxelMap::FreeSpaceTest::Test(int begin, int end) {
  // The voxels are tested at their cells' centres, so only the block headers are read
  // until a voxel is found free (few are): loading the voxels' centroids was most of the
  // test's time (a frame tests ~10^5 voxels spread over the map). The depth must then lie
  // beyond the cell's far side (centre + half its diagonal), where the centroid may be,
  // by the tolerance, over the pooled blocks around the centre's pixel (PooledDepth).
  constexpr int kSub = 256;
  int tested[kSub];
  // Local copies for the voxel loop: its byte stores could alias the members, which
  // would then be reloaded for every voxel.
  const Eigen::Matrix3f Rv = R_ * vs_;  // camera-frame offsets of one voxel edge along x, y, z
  const Eigen::Vector3f centre0 = Rv * Eigen::Vector3f::Constant(0.5f) + t_;  // voxel 0's centre, block origin 0
  const float fxc = fx_, fyc = fy_, cxc = cx_, cyc = cy_, Wc = W_, Hc = H_, margin_c = margin_, sigmas_c = sigmas_;
  const float half_diagonal = half_diagonal_;
  const float ratio = miss_ratio_;
  const int cap = max_count_, min_m = min_misses_;
  const float* const depth = pooled_.nearest.ptr<float>(0);
  const std::size_t depth_step = pooled_.nearest.step1();
  const BlockStore::View blocks = im_.blocks.view();
  std::uint64_t* const removal = remove_.data();
  // Camera-frame x, y, z of the four voxel centres of a line (x = 0..3 in the block),
  // from the line's first.
  const F4 dx = Rv(0, 0) * kLaneX, dy = Rv(1, 0) * kLaneX, dz = Rv(2, 0) * kLaneX;
  for (int s0 = begin; s0 < end; s0 += kSub) {
    int count = 0;
    for (int bi = s0; bi < std::min(end, s0 + kSub); ++bi) {
      if (MayBeSeenThrough(blocks.header(bi))) tested[count++] = bi;
    }
    for (int k = 0; k < count; ++k) {
      const int bi = tested[k];
      const BlockHeader& header = blocks.header(bi);
      const Eigen::Vector3f p0 = Rv * header.origin.cast<float>() + centre0;
      const std::uint64_t test = Candidates(header);
      // Four voxels at a time: the four of a line x = 0..3 of the block.
      for (int line = 0; line < kBlockVoxels / 4; ++line) {
        const int bits = static_cast<int>((test >> (4 * line)) & 0xF);
        if (bits == 0) continue;
        const float ly = static_cast<float>(line & kBlockMask), lz = static_cast<float>(line >> kBlockShift);
        const F4 px = (p0.x() + Rv(0, 1) * ly + Rv(0, 2) * lz) + dx;
        const F4 py = (p0.y() + Rv(1, 1) * ly + Rv(1, 2) * lz) + dy;
        const F4 pz = (p0.z() + Rv(2, 1) * ly + Rv(2, 2) * lz) + dz;
        const F4 inv_z = 1.0f / pz;
        const F4 fu = fxc * px * inv_z + cxc, fv = fyc * py * inv_z + cyc;
        const I4 inside = (pz > 0) & (fu >= 0) & (fv >= 0) & (fu < Wc) & (fv < Hc) & ((kLaneBit & bits) != 0);
        if (LaneBits(inside) == 0) continue;
        const I4 at = (__builtin_convertvector(fv, I4) * static_cast<std::int32_t>(depth_step) + __builtin_convertvector(fu, I4)) & inside;
        const F4 d = {depth[at[0]], depth[at[1]], depth[at[2]], depth[at[3]]};  // (lanes outside read pixel 0)
        const F4 zq = pz - 0.4f;
        const F4 sigma = 0.0012f + 0.0019f * zq * zq;
        const F4 tolerance = Max(F4{} + margin_c, sigmas_c * sigma) + half_diagonal;
        // The camera sees past these voxels (where it has depth): free now.
        const int free = LaneBits(inside & (d > 0) & (d > pz + tolerance));
        for (int f = free; f != 0; f &= f - 1) {
          const int slot = 4 * line + std::countr_zero(static_cast<unsigned>(f));
          Voxel& c = blocks.voxels(bi)[slot];
          const int misses = c.misses + (c.misses < cap);  // (max_count <= 255)
          c.misses = static_cast<std::uint8_t>(misses);
          if (misses >= min_m && misses > ratio * c.hits) removal[bi] |= 1ull << slot;
        }
      }
    }
  }
}

std::size_t VoxelMap::CarveFreeSpace(const PooledDepth& pooled, const PinholeCamera& camera,
                                     const Eigen::Isometry3d& world_from_camera, bool after_insert) {
  FreeSpaceTest test(*this, pooled, camera, world_from_camera, after_insert);
  ParallelFor(test.blocks(), 0, [&](int begin, int end) { test.Test(begin, end); }, 512);
  return test.Finish();
}

std::size_t VoxelMap::KeepWithin(const Eigen::Vector3f& centre, double radius) {
  Impl& im = *impl_;
  const float r2 = static_cast<float>(radius * radius);
  std::size_t removed = 0;
  const float vs = static_cast<float>(options_.voxel_size);
  im.ForEachVoxel([&](std::uint32_t b, int slot, const Voxel& v) {
    if ((im.Centroid(im.blocks.header(b).origin, slot, v, vs) - centre).squaredNorm() > r2) {
      im.RemoveVoxel(b, slot);
      ++removed;
    }
  });
  im.CompactBlocks();
  return removed;
}

PointCloud VoxelMap::ToPointCloud() const {
  PointCloud out;
  const float vs = static_cast<float>(options_.voxel_size);
  impl_->ForEachVoxel([&](std::uint32_t b, int slot, const Voxel& v) {
    if (v.hits < options_.min_hits) return;
    out.points.push_back(impl_->Centroid(impl_->blocks.header(b).origin, slot, v, vs));
    out.colors.push_back({static_cast<std::uint8_t>((v.rgb[0] + 128) >> 8), static_cast<std::uint8_t>((v.rgb[1] + 128) >> 8),
                          static_cast<std::uint8_t>((v.rgb[2] + 128) >> 8)});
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
  problems.Require(global_stride >= 1, "global_stride must be >= 1");
  problems.ThrowIfAny();
}

struct LocalGlobalMap::Scratch {
  std::vector<RunBuffer> local_runs, global_runs;  // per band of rows
  PooledDepth pooled, pooled_global;  // the global one only when its window differs
  std::vector<std::uint8_t> global_column;  // 1 for the columns the global map takes
};

LocalGlobalMap::LocalGlobalMap(const LocalGlobalMapOptions& options)
    : options_(options), local_(options.local), global_(options.global), scratch_(std::make_unique<Scratch>()) {
  options_.Check();
}
LocalGlobalMap::~LocalGlobalMap() = default;
LocalGlobalMap::LocalGlobalMap(LocalGlobalMap&&) noexcept = default;
LocalGlobalMap& LocalGlobalMap::operator=(LocalGlobalMap&&) noexcept = default;

void LocalGlobalMap::AddFrame(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                              const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask) {
  using Clock = std::chrono::steady_clock;
  auto t0 = Clock::now();
  auto lap = [&t0](double& into) {
    const auto t1 = Clock::now();
    into += std::chrono::duration<double>(t1 - t0).count();
    t0 = t1;
  };
  // A lap of a loop over both maps, shared between them by their thread time.
  auto split_lap = [&t0](double local_time, double global_time, double& local_into, double& global_into) {
    const auto t1 = Clock::now();
    const double loop = std::chrono::duration<double>(t1 - t0).count(), all = local_time + global_time;
    local_into += all > 0 ? loop * local_time / all : loop;
    global_into += all > 0 ? loop * global_time / all : 0;
    t0 = t1;
  };
  MapTimings& sec = stats_.seconds;
  BackprojectOptions bp;
  bp.min_depth = options_.min_depth;
  bp.max_depth = options_.max_depth;
  bp.stride = options_.stride;
  const DepthBackprojector frame(depth, color, camera, bp, mask, world_from_camera);
  Scratch& scratch = *scratch_;
  // Both maps' runs are built while back-projecting, and their blocks looked up, in
  // parallel over bands of rows; the bands are fixed, so the maps are the same whatever
  // the thread count.
  constexpr int kBandRows = 16;
  const int gs = options_.global_stride;
  const int bands = (frame.rows() + kBandRows - 1) / kBandRows;
  scratch.local_runs.resize(bands);
  scratch.global_runs.resize(bands);
  const float inv_local = static_cast<float>(1.0 / options_.local.voxel_size);
  const float inv_global = static_cast<float>(1.0 / options_.global.voxel_size);
  // The bands also pool the depth for the free-space test (their rows are in cache).
  const bool carve = options_.carve_free_space && stats_.frames > 0;
  if (carve) StartPooling(frame.depth(), mask, options_.local.free_window, scratch.pooled);
  const int pool_window = options_.local.free_window, pooled_rows = scratch.pooled.blocks.rows;
  const int stride = options_.stride;
  // The columns the global map takes (a table: `i % gs` per pixel compiled to a division).
  scratch.global_column.assign(frame.columns(), 0);
  for (int i = 0; i < frame.columns(); i += gs) scratch.global_column[i] = 1;
  const std::uint8_t* const global_column = scratch.global_column.data();
  ParallelFor(bands, 0, [&](int begin, int end) {
    RunMerger local_merger, global_merger;  // per map: they cache its block ids
    for (int band = begin; band < end; ++band) {
      const int r0 = band * kBandRows, r1 = std::min(frame.rows(), (band + 1) * kBandRows);
      const std::size_t capacity = static_cast<std::size_t>(r1 - r0) * frame.columns();
      RunBuffer& local = scratch.local_runs[band];
      RunBuffer& global = scratch.global_runs[band];
      local.Reset(capacity);
      global.Reset(capacity);
      {
        RunWriter to_local(local, inv_local), to_global(global, inv_global);
        for (int r = r0; r < r1; ++r) {
          if (r % gs != 0) {
            frame.ForEachKept(r, [&](int, F4 p, F4 c) { to_local.Add(p, c); });
          } else {
            frame.ForEachKept(r, [&](int i, F4 p, F4 c) {
              to_local.Add(p, c);
              if (global_column[i]) to_global.Add(p, c);
            });
          }
        }
      }
      local_.PrepareRuns(local, local_merger);
      global_.PrepareRuns(global, global_merger);
      if (carve) {  // the pooled rows that start in the band's image rows
        auto first_pooled = [&](int sampled_row) { return (sampled_row * stride + pool_window - 1) / pool_window; };
        const int p0 = std::min(first_pooled(r0), pooled_rows);
        const int p1 = band == bands - 1 ? pooled_rows : std::min(first_pooled(r1), pooled_rows);
        PoolRows(frame.depth(), mask, p0, p1, scratch.pooled);
      }
    }
  });
  if (carve) FinishPooling(scratch.pooled);
  lap(sec.backproject);
  // Both maps' updates in one parallel loop over the halves of their blocks (the local
  // map's halves first: they are the larger).
  local_.BeginInsert(scratch.local_runs);
  global_.BeginInsert(scratch.global_runs);
  std::size_t added[4] = {0, 0, 0, 0};
  double part_seconds[4] = {0, 0, 0, 0};
  ParallelFor(4, 0, [&](int begin, int end) {
    for (int part = begin; part < end; ++part) {
      const auto start = Clock::now();
      added[part] = part < 2 ? local_.InsertPart(scratch.local_runs, part) : global_.InsertPart(scratch.global_runs, part - 2);
      part_seconds[part] = std::chrono::duration<double>(Clock::now() - start).count();
    }
  });
  local_.EndInsert(added[0] + added[1]);
  global_.EndInsert(added[2] + added[3]);
  split_lap(part_seconds[0] + part_seconds[1], part_seconds[2] + part_seconds[3], sec.insert_local, sec.insert_global);
  // Then free space, testing only voxels this frame did not hit: the frame does not see
  // through what it sees, and what it sees is most of what is in view. Both maps in one
  // parallel loop over their blocks.
  if (carve) {
    const PooledDepth* global_pooled = &scratch.pooled;
    if (options_.global.free_window != options_.local.free_window) {
      PoolDepth(frame.depth(), mask, options_.global.free_window, scratch.pooled_global);
      global_pooled = &scratch.pooled_global;
    }
    VoxelMap::FreeSpaceTest local_test(local_, scratch.pooled, camera, world_from_camera, true);
    VoxelMap::FreeSpaceTest global_test(global_, *global_pooled, camera, world_from_camera, true);
    const int nl = local_test.blocks(), ng = global_test.blocks();
    std::atomic<std::int64_t> nanoseconds[2] = {0, 0};  // thread time per map
    auto timed = [&](int which, auto&& fn) {
      const auto start = Clock::now();
      fn();
      nanoseconds[which] += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count();
    };
    ParallelFor(nl + ng, 0, [&](int begin, int end) {
      if (begin < nl) timed(0, [&] { local_test.Test(begin, std::min(end, nl)); });
      if (end > nl) timed(1, [&] { global_test.Test(std::max(begin, nl) - nl, end - nl); });
    }, 512);
    stats_.removed_free += local_test.Finish() + global_test.Finish();
    split_lap(static_cast<double>(nanoseconds[0]), static_cast<double>(nanoseconds[1]), sec.carve_local, sec.carve_global);
  }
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
