#pragma once
// Hashed uniform grids shared by the filters, the TSDF and the maps.
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

namespace vitrine::cloud {

// Cell coordinates are packed into 21 bits each (offset by 2^20), so they must lie in
// [-kMaxCellIndex, kMaxCellIndex).
constexpr int kMaxCellIndex = 1 << 20;

inline std::uint64_t PackCell(int x, int y, int z) {
  constexpr std::uint64_t mask = (1ull << 21) - 1;
  return ((static_cast<std::uint64_t>(x + kMaxCellIndex) & mask) << 42) |
         ((static_cast<std::uint64_t>(y + kMaxCellIndex) & mask) << 21) |
         (static_cast<std::uint64_t>(z + kMaxCellIndex) & mask);
}
inline Eigen::Vector3i UnpackCell(std::uint64_t key) {
  constexpr std::uint64_t mask = (1ull << 21) - 1;
  return {static_cast<int>((key >> 42) & mask) - kMaxCellIndex, static_cast<int>((key >> 21) & mask) - kMaxCellIndex,
          static_cast<int>(key & mask) - kMaxCellIndex};
}

// Open-addressing hash map from packed cell keys to 32-bit values (linear probing,
// grows at 50 % load). Much faster than std::unordered_map for this use.
class CellMap {
 public:
  static constexpr std::uint64_t kEmpty = ~0ull;
  static constexpr std::uint32_t kNone = ~0u;

  explicit CellMap(std::size_t expected = 1024);
  // Value stored for `key`, inserting `value` first when the key is new.
  std::uint32_t FindOrInsert(std::uint64_t key, std::uint32_t value);
  // Value for `key` or kNone.
  std::uint32_t Find(std::uint64_t key) const {
    std::size_t i = Hash(key) & mask_;
    for (;;) {
      const std::uint64_t k = keys_[i];
      if (k == key) return values_[i];
      if (k == kEmpty) return kNone;
      i = (i + 1) & mask_;
    }
  }
  // Starts loading the slot where `key` is probed first (a lookup soon after then hits the cache).
  void Prefetch(std::uint64_t key) const {
    const std::size_t i = Hash(key) & mask_;
    __builtin_prefetch(&keys_[i]);
    __builtin_prefetch(&values_[i]);
  }
  // Removes `key` (backward-shift deletion keeps probing correct); true when it was present.
  bool Erase(std::uint64_t key);
  std::size_t size() const { return size_; }
  std::size_t capacity() const { return keys_.size(); }
  std::size_t MemoryBytes() const { return keys_.capacity() * 8 + values_.capacity() * 4; }
  void Clear();
  // Calls fn(key, value) for every entry.
  template <typename Fn>
  void ForEach(Fn&& fn) const {
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      if (keys_[i] != kEmpty) fn(keys_[i], values_[i]);
    }
  }

 private:
  static std::size_t Hash(std::uint64_t k) {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdull;
    k ^= k >> 33;
    return static_cast<std::size_t>(k);
  }
  void Grow();

  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> values_;
  std::size_t mask_ = 0;
  std::size_t size_ = 0;
};

// Items grouped by cell (a counting sort): cells are numbered in the order their keys
// first appear (a run of equal keys costs one hash lookup), and `index` (empty) receives
// key -> cell. Cell c's items are order[start[c], start[c + 1]), in input order.
struct CellBins {
  std::vector<std::uint64_t> keys;   // key of each cell
  std::vector<std::uint32_t> start;  // cell count + 1 offsets into `order`
  std::vector<std::uint32_t> order;  // item indices, cell by cell
};
CellBins BinByCell(const std::vector<std::uint64_t>& item_keys, CellMap& index);

// Points bucketed by a cubic grid (cell edge `cell`). The points are copied in
// cell order, so a query scans contiguous memory.
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3f>& points, double cell);

  // Point indices grouped by cell, cells in order of their first point.
  const std::vector<std::uint32_t>& order() const { return order_; }
  // sorted()[k] == points[order()[k]].
  const std::vector<Eigen::Vector3f>& sorted() const { return sorted_; }

  // Number of non-empty cells; cell c holds sorted()[CellBegin(c), CellEnd(c)).
  std::size_t cell_count() const { return start_.size() - 1; }
  std::uint32_t CellBegin(std::size_t c) const { return start_[c]; }
  std::uint32_t CellEnd(std::size_t c) const { return start_[c + 1]; }
  // Integer coordinates of cell c.
  Eigen::Vector3i CellCoord(std::size_t c) const { return UnpackCell(cell_keys_[c]); }
  // Calls fn(points, ids, count) for every non-empty cell within `radius` of cell c's box.
  template <typename Fn>
  void ForEachCellNear(std::size_t c, double radius, Fn&& fn) const {
    const Eigen::Vector3i cc = CellCoord(c);
    const int reach = static_cast<int>(std::ceil(radius * inv_cell_));
    const double r2 = radius * radius * (1 + 1e-9) + 1e-12;
    auto gap = [&](int d) { const double g = std::max(0, std::abs(d) - 1) * cell_; return g * g; };
    for (int dx = -reach; dx <= reach; ++dx) {
      for (int dy = -reach; dy <= reach; ++dy) {
        const double gxy = gap(dx) + gap(dy);
        if (gxy > r2) continue;
        for (int dz = -reach; dz <= reach; ++dz) {
          if (gxy + gap(dz) > r2) continue;
          const std::uint32_t n = cells_.Find(PackCell(cc.x() + dx, cc.y() + dy, cc.z() + dz));
          if (n == CellMap::kNone) continue;
          fn(sorted_.data() + start_[n], order_.data() + start_[n], start_[n + 1] - start_[n]);
        }
      }
    }
  }

  // Calls fn(points, ids, count) for every non-empty cell that intersects the ball of
  // `radius` around p (cells whose box is farther are skipped), p's own cell first;
  // stops when fn returns false.
  template <typename Fn>
  void ForEachNeighbourCell(const Eigen::Vector3f& p, double radius, Fn&& fn) const {
    const double px = p.x() - origin_.x(), py = p.y() - origin_.y(), pz = p.z() - origin_.z();
    const int cx = static_cast<int>(std::floor(px * inv_cell_)), cy = static_cast<int>(std::floor(py * inv_cell_)),
              cz = static_cast<int>(std::floor(pz * inv_cell_));
    auto visit = [&](int x, int y, int z) {
      const std::uint32_t c = cells_.Find(PackCell(x, y, z));
      if (c == CellMap::kNone) return true;
      return static_cast<bool>(fn(sorted_.data() + start_[c], order_.data() + start_[c], start_[c + 1] - start_[c]));
    };
    if (!visit(cx, cy, cz)) return;
    const int x0 = static_cast<int>(std::floor((px - radius) * inv_cell_));
    const int x1 = static_cast<int>(std::floor((px + radius) * inv_cell_));
    const int y0 = static_cast<int>(std::floor((py - radius) * inv_cell_));
    const int y1 = static_cast<int>(std::floor((py + radius) * inv_cell_));
    const int z0 = static_cast<int>(std::floor((pz - radius) * inv_cell_));
    const int z1 = static_cast<int>(std::floor((pz + radius) * inv_cell_));
    // Squared distance from p to the cell slab [i, i+1) * cell along one axis.
    auto gap2 = [&](double q, int i) {
      const double lo = i * cell_, hi = lo + cell_;
      const double d = q < lo ? lo - q : (q > hi ? q - hi : 0.0);
      return d * d;
    };
    const double r2 = radius * radius * (1 + 1e-9) + 1e-12;  // never prune a cell that may hold a hit
    for (int x = x0; x <= x1; ++x) {
      const double gx = gap2(px, x);
      for (int y = y0; y <= y1; ++y) {
        const double gxy = gx + gap2(py, y);
        if (gxy > r2) continue;
        for (int z = z0; z <= z1; ++z) {
          if (x == cx && y == cy && z == cz) continue;
          if (gxy + gap2(pz, z) > r2) continue;
          if (!visit(x, y, z)) return;
        }
      }
    }
  }

 private:
  Eigen::Vector3d origin_;
  double cell_;
  double inv_cell_;
  CellMap cells_;
  std::vector<std::uint32_t> start_;  // cell c holds order_[start_[c], start_[c+1])
  std::vector<std::uint32_t> order_;
  std::vector<Eigen::Vector3f> sorted_;
  std::vector<std::uint64_t> cell_keys_;  // key of cell c
};

}  // namespace vitrine::cloud
