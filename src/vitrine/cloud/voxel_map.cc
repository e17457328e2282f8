#include "vitrine/cloud/voxel_map.h"

#include <cmath>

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
  std::uint32_t last_insert = 0;       // Insert() call that last counted a hit
  std::uint64_t key = 0;
};

}  // namespace

struct VoxelMap::Impl {
  CellMap index{1024};
  std::vector<Cell> cells;  // dense; removal swaps the last cell into the hole
  std::uint32_t inserts = 0;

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
  const float cap = static_cast<float>(options_.max_count);
  Impl& im = *impl_;
  const std::uint32_t insert_id = ++im.inserts;
  std::uint64_t last_key = ~0ull;
  std::uint32_t id = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f s = points[i] * inv;
    if (!(s.cwiseAbs().maxCoeff() < kMaxCellIndex - 1)) continue;  // non-finite or off the grid
    const std::uint64_t key = PackCell(static_cast<int>(std::floor(s.x())), static_cast<int>(std::floor(s.y())),
                                       static_cast<int>(std::floor(s.z())));
    if (key != last_key) {
      last_key = key;
      id = im.index.FindOrInsert(key, static_cast<std::uint32_t>(im.cells.size()));
      if (id == im.cells.size()) {
        im.cells.emplace_back();
        im.cells.back().key = key;
      }
    }
    Cell& c = im.cells[id];
    if (c.n >= cap) {  // saturate: keep the mean, make room for new evidence
      const float k = (cap - 1) / c.n;
      c.sum *= k;
      for (auto& v : c.rgb) v *= k;
      c.n = cap - 1;
    }
    c.sum += points[i];
    c.n += 1;
    if (!colors.empty()) {
      c.rgb[0] += colors[i].r;
      c.rgb[1] += colors[i].g;
      c.rgb[2] += colors[i].b;
    }
    if (c.last_insert != insert_id) {
      c.last_insert = insert_id;
      if (c.hits < options_.max_count) ++c.hits;
    }
  }
}

std::size_t VoxelMap::CarveFreeSpace(const cv::Mat& depth, const PinholeCamera& camera,
                                     const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask) {
  if (depth.type() != CV_32FC1) throw InputError("depth", "must be CV_32F metres");
  Impl& im = *impl_;
  const Eigen::Isometry3f cam_from_world = world_from_camera.inverse().cast<float>();
  const float margin = static_cast<float>(options_.free_margin);
  const int n = static_cast<int>(im.cells.size());
  std::vector<std::uint8_t> remove(n, 0);
  ParallelFor(n, 0, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      Cell& c = im.cells[i];
      const Eigen::Vector3f p = cam_from_world * (c.sum / c.n);
      if (p.z() <= 0) continue;
      const int u = static_cast<int>(std::lround(camera.fx * p.x() / p.z() + camera.cx));
      const int v = static_cast<int>(std::lround(camera.fy * p.y() / p.z() + camera.cy));
      if (u < 0 || v < 0 || u >= depth.cols || v >= depth.rows) continue;
      if (!mask.empty() && mask.at<std::uint8_t>(v, u) == 0) continue;
      const float d = depth.at<float>(v, u);
      if (!(d > 0) || !std::isfinite(d)) continue;
      if (d > p.z() + margin) {  // the camera sees past this voxel: it is free now
        if (c.misses < options_.max_count) ++c.misses;
        if (c.misses > options_.miss_ratio * c.hits) remove[i] = 1;
      }
    }
  }, 1024);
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
  BackprojectOptions bp;
  bp.min_depth = options_.min_depth;
  bp.max_depth = options_.max_depth;
  bp.stride = options_.stride;
  const PointCloud points = DepthToCloud(depth, color, camera, bp, mask, world_from_camera);
  cv::Mat depth_f;
  if (depth.type() == CV_32F) depth_f = depth;
  else depth.convertTo(depth_f, CV_32F, depth.type() == CV_16U ? 1e-3 : 1.0);
  if (options_.carve_free_space && stats_.frames > 0) {
    stats_.removed_free += local_.CarveFreeSpace(depth_f, camera, world_from_camera, mask);
    stats_.removed_free += global_.CarveFreeSpace(depth_f, camera, world_from_camera, mask);
  }
  local_.Insert(points.points, points.colors);
  global_.Insert(points.points, points.colors);
  ++stats_.frames;
  const Eigen::Isometry3d delta = keyframe_.inverse() * world_from_camera;
  const double angle = Eigen::AngleAxisd(delta.linear()).angle() * 180.0 / M_PI;
  if (stats_.keyframes == 0 || delta.translation().norm() > options_.keyframe_distance ||
      angle > options_.keyframe_angle_deg) {
    keyframe_ = world_from_camera;
    ++stats_.keyframes;
    local_.KeepWithin(keyframe_.translation().cast<float>(), options_.local_radius);
  }
}

MapStats LocalGlobalMap::stats() const {
  MapStats s = stats_;
  s.local_voxels = local_.size();
  s.global_voxels = global_.size();
  s.memory_bytes = local_.MemoryBytes() + global_.MemoryBytes();
  return s;
}

}  // namespace vitrine::cloud
