#include "vitrine/cloud/spatial_hash.h"

#include <fmt/format.h>

#include <bit>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {

CellMap::CellMap(std::size_t expected) {
  const std::size_t cap = std::bit_ceil(std::max<std::size_t>(16, expected * 2));
  keys_.assign(cap, kEmpty);
  values_.assign(cap, 0);
  mask_ = cap - 1;
}

void CellMap::Clear() {
  std::fill(keys_.begin(), keys_.end(), kEmpty);
  size_ = 0;
}

std::uint32_t CellMap::FindOrInsert(std::uint64_t key, std::uint32_t value) {
  std::size_t i = Hash(key) & mask_;
  for (;;) {
    const std::uint64_t k = keys_[i];
    if (k == key) return values_[i];
    if (k == kEmpty) break;
    i = (i + 1) & mask_;
  }
  if ((size_ + 1) * 2 > keys_.size()) {
    Grow();
    return FindOrInsert(key, value);
  }
  keys_[i] = key;
  values_[i] = value;
  ++size_;
  return value;
}

bool CellMap::Erase(std::uint64_t key) {
  std::size_t i = Hash(key) & mask_;
  for (;;) {
    if (keys_[i] == key) break;
    if (keys_[i] == kEmpty) return false;
    i = (i + 1) & mask_;
  }
  // Backward-shift: move later entries of the probe run into the hole.
  std::size_t hole = i;
  std::size_t j = i;
  for (;;) {
    j = (j + 1) & mask_;
    if (keys_[j] == kEmpty) break;
    const std::size_t home = Hash(keys_[j]) & mask_;
    // Entry j may move to `hole` when its home is not in (hole, j] cyclically.
    const bool between = hole <= j ? (home > hole && home <= j) : (home > hole || home <= j);
    if (!between) {
      keys_[hole] = keys_[j];
      values_[hole] = values_[j];
      hole = j;
    }
  }
  keys_[hole] = kEmpty;
  --size_;
  return true;
}

void CellMap::Grow() {
  std::vector<std::uint64_t> old_keys = std::move(keys_);
  std::vector<std::uint32_t> old_values = std::move(values_);
  keys_.assign(old_keys.size() * 2, kEmpty);
  values_.assign(old_keys.size() * 2, 0);
  mask_ = keys_.size() - 1;
  size_ = 0;
  for (std::size_t i = 0; i < old_keys.size(); ++i) {
    if (old_keys[i] != kEmpty) FindOrInsert(old_keys[i], old_values[i]);
  }
}

CellBins BinByCell(const std::vector<std::uint64_t>& item_keys, CellMap& index) {
  const std::size_t n = item_keys.size();
  CellBins bins;
  std::vector<std::uint32_t> cell_of(n), count;
  std::uint64_t last_key = ~0ull;
  std::uint32_t last = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (item_keys[i] != last_key) {
      last_key = item_keys[i];
      last = index.FindOrInsert(last_key, static_cast<std::uint32_t>(count.size()));
      if (last == count.size()) {
        count.push_back(0);
        bins.keys.push_back(last_key);
      }
    }
    cell_of[i] = last;
    ++count[last];
  }
  bins.start.assign(count.size() + 1, 0);
  for (std::size_t c = 0; c < count.size(); ++c) bins.start[c + 1] = bins.start[c] + count[c];
  bins.order.resize(n);
  std::vector<std::uint32_t> fill(bins.start.begin(), bins.start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) bins.order[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
  return bins;
}

PointGrid::PointGrid(const std::vector<Eigen::Vector3f>& points, double cell)
    : cell_(cell), inv_cell_(1.0 / cell), cells_(std::max<std::size_t>(1024, points.size() / 8)) {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  for (const auto& p : points) lo = lo.cwiseMin(p);
  origin_ = points.empty() ? Eigen::Vector3d(Eigen::Vector3d::Zero()) : Eigen::Vector3d(lo.cast<double>());
  const std::size_t n = points.size();
  std::vector<std::uint64_t> keys(n);
  ParallelFor(static_cast<int>(n), 0, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      const Eigen::Vector3d r = (points[i].cast<double>() - origin_) * inv_cell_;
      // Written so that NaN (a non-finite point, or inf * 0) fails too: the int conversion below would be undefined.
      if (!(r.x() < kMaxCellIndex - 2 && r.y() < kMaxCellIndex - 2 && r.z() < kMaxCellIndex - 2)) {
        throw InputError("point cloud", fmt::format("its extent spans more than {} grid cells of {:.3g} (or a point is "
                                                    "not finite): the cell is too small for the cloud's extent",
                                                    kMaxCellIndex - 2, cell));
      }
      keys[i] = PackCell(static_cast<int>(r.x()), static_cast<int>(r.y()), static_cast<int>(r.z()));
    }
  }, 1 << 14);
  CellBins bins = BinByCell(keys, cells_);
  cell_keys_ = std::move(bins.keys);
  start_ = std::move(bins.start);
  order_ = std::move(bins.order);
  sorted_.resize(n);
  for (std::size_t k = 0; k < n; ++k) sorted_[k] = points[order_[k]];
}

}  // namespace vitrine::cloud
