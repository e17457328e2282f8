#include "vitrine/cloud/tsdf.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>

#include "vitrine/cloud/marching_cubes.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {
namespace {

constexpr int kB = TsdfVolume::kBlockSize;
constexpr int kBlockVoxels = kB * kB * kB;

struct Voxel {
  float tsdf = 0;    // in units of the truncation, [-1, 1]
  float weight = 0;  // 0 = unobserved
  std::uint8_t r = 0, g = 0, b = 0, pad = 0;
};

struct Block {
  Eigen::Vector3i coord;  // block coordinates: voxel = coord * kB + local
  std::array<Voxel, kBlockVoxels> voxels;
};

inline int LocalIndex(int x, int y, int z) { return x + kB * (y + kB * z); }
inline int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

}  // namespace

struct TsdfVolume::Impl {
  CellMap map{4096};
  std::vector<std::unique_ptr<Block>> blocks;  // stable addresses while growing
  std::uint32_t frame = 0;

  std::vector<std::uint32_t> last_frame;  // per block: the last frame that touched it (apart from the blocks: a dense array)
  std::vector<std::vector<std::uint64_t>> band_keys;  // Integrate's per-band block lists, kept for their capacity

  // The block with key `key` (PackCell of block coordinates), made when missing.
  std::uint32_t FindOrAdd(std::uint64_t key) {
    const std::uint32_t id = map.FindOrInsert(key, static_cast<std::uint32_t>(blocks.size()));
    if (id == blocks.size()) {
      blocks.push_back(std::make_unique<Block>());
      blocks.back()->coord = UnpackCell(key);
      last_frame.push_back(~0u);
    }
    return id;
  }
  const Block* Find(const Eigen::Vector3i& c) const {
    const std::uint32_t id = map.Find(PackCell(c.x(), c.y(), c.z()));
    return id == CellMap::kNone ? nullptr : blocks[id].get();
  }
};

void TsdfOptions::Check() const {
  ProblemList problems("TSDF options");
  problems.Require(voxel_size > 0 && std::isfinite(voxel_size), "voxel_size must be > 0");
  problems.Require(truncation >= voxel_size, "truncation must be >= voxel_size");
  problems.Require(min_depth >= 0 && max_depth > min_depth, "need 0 <= min_depth < max_depth");
  problems.Require(max_weight >= 1, "max_weight must be >= 1");
  problems.Require(allocation_stride >= 1, "allocation_stride must be >= 1");
  problems.Require(max_blocks >= 1, "max_blocks must be >= 1");
  problems.ThrowIfAny();
}

TsdfVolume::TsdfVolume(const TsdfOptions& options) : options_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
}
TsdfVolume::~TsdfVolume() = default;
TsdfVolume::TsdfVolume(TsdfVolume&&) noexcept = default;
TsdfVolume& TsdfVolume::operator=(TsdfVolume&&) noexcept = default;

std::size_t TsdfVolume::block_count() const { return impl_->blocks.size(); }
std::size_t TsdfVolume::MemoryBytes() const {
  return impl_->blocks.size() * (sizeof(Block) + sizeof(void*)) + impl_->map.MemoryBytes();
}

float TsdfVolume::SignedDistance(const Eigen::Vector3i& v) const {
  const Eigen::Vector3i c(FloorDiv(v.x(), kB), FloorDiv(v.y(), kB), FloorDiv(v.z(), kB));
  const Block* b = impl_->Find(c);
  if (!b) return std::numeric_limits<float>::quiet_NaN();
  const Eigen::Vector3i l = v - c * kB;
  const Voxel& vox = b->voxels[LocalIndex(l.x(), l.y(), l.z())];
  if (vox.weight <= 0) return std::numeric_limits<float>::quiet_NaN();
  return vox.tsdf * static_cast<float>(options_.truncation);
}

void TsdfVolume::Integrate(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                           const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask) {
  camera.Check();
  if (depth.empty() || depth.type() != CV_32FC1) throw InputError("depth", "must be a non-empty CV_32F image (metres)");
  if (!color.empty() && (color.size() != depth.size() || color.type() != CV_8UC3)) {
    throw InputError("colour image", "must be 8-bit BGR with the depth map's size");
  }
  if (!mask.empty() && (mask.size() != depth.size() || mask.type() != CV_8UC1)) {
    throw InputError("mask", "must be 8-bit single channel with the depth map's size");
  }
  const float vs = static_cast<float>(options_.voxel_size);
  const float trunc = static_cast<float>(options_.truncation);
  const float zmin = static_cast<float>(options_.min_depth), zmax = static_cast<float>(options_.max_depth);
  const float fx = camera.fx, fy = camera.fy, cx = camera.cx, cy = camera.cy;
  auto depth_ok = [&](float d, int u, int v) {
    return d >= zmin && d <= zmax && (mask.empty() || mask.at<std::uint8_t>(v, u) != 0);
  };
  Impl& im = *impl_;
  const std::uint32_t frame = ++im.frame;
  const Eigen::Matrix3f R = world_from_camera.linear().cast<float>();
  const Eigen::Vector3f t = world_from_camera.translation().cast<float>();

  // 1. Allocate the blocks that the truncation band around each observed point touches.
  // The rays are cast in parallel over bands of rows, each band listing the blocks its
  // rays cross in scan order; one pass over the bands in order then finds or makes the
  // blocks, so ids and the active list come out as a serial scan gives them.
  const float block_m = vs * kB;
  const float inv_block = 1.0f / block_m;
  const int stride = options_.allocation_stride;
  const int sampled_rows = (depth.rows + stride - 1) / stride;
  constexpr int kBandRows = 8;  // sampled rows per band
  const int bands = (sampled_rows + kBandRows - 1) / kBandRows;
  std::vector<std::vector<std::uint64_t>>& band_keys = im.band_keys;
  if (static_cast<int>(band_keys.size()) < bands) band_keys.resize(bands);
  ParallelFor(bands, options_.threads, [&](int band_begin, int band_end) {
    for (int band = band_begin; band < band_end; ++band) {
      std::vector<std::uint64_t>& keys = band_keys[band];
      keys.clear();
      // Neighbouring rays mostly cross the same blocks: a small direct-mapped set drops
      // most repeats here (the pass below drops the rest).
      std::array<std::uint64_t, 256> seen;
      seen.fill(~0ull);  // PackCell never gives it
      auto visit = [&](const Eigen::Vector3i& c) {
        const std::uint64_t key = PackCell(c.x(), c.y(), c.z());
        std::uint64_t& slot = seen[(key * 0x9E3779B97F4A7C15ull) >> 56];
        if (slot == key) return;
        slot = key;
        keys.push_back(key);
      };
      const int v_end = std::min(depth.rows, (band + 1) * kBandRows * stride);
      for (int v = band * kBandRows * stride; v < v_end; v += stride) {
        const float* drow = depth.ptr<float>(v);
        for (int u = 0; u < depth.cols; u += stride) {
          const float d = drow[u];
          if (!depth_ok(d, u, v)) continue;
          const Eigen::Vector3f ray((u - cx) / fx, (v - cy) / fy, 1.0f);
          // Every block the segment [d - trunc, d + trunc] along the ray crosses (3D DDA,
          // Amanatides & Woo), in block units.
          const Eigen::Vector3f a = (R * (ray * std::max(d - trunc, 0.0f)) + t) * inv_block;
          const Eigen::Vector3f b = (R * (ray * (d + trunc)) + t) * inv_block;
          const Eigen::Vector3f dir = b - a;
          Eigen::Vector3i c = a.array().floor().cast<int>();
          const Eigen::Vector3i end_c = b.array().floor().cast<int>();
          Eigen::Vector3i step;
          Eigen::Vector3f t_max, t_delta;
          for (int k = 0; k < 3; ++k) {
            step[k] = dir[k] > 0 ? 1 : (dir[k] < 0 ? -1 : 0);
            const float next = step[k] > 0 ? c[k] + 1.0f : static_cast<float>(c[k]);
            t_max[k] = step[k] != 0 ? (next - a[k]) / dir[k] : std::numeric_limits<float>::infinity();
            t_delta[k] = step[k] != 0 ? std::abs(1.0f / dir[k]) : std::numeric_limits<float>::infinity();
          }
          visit(c);
          for (int guard = 0; c != end_c && guard < 64; ++guard) {
            int k = 0;
            if (t_max[1] < t_max[k]) k = 1;
            if (t_max[2] < t_max[k]) k = 2;
            if (t_max[k] > 1.0f) break;
            c[k] += step[k];
            t_max[k] += t_delta[k];
            visit(c);
          }
          visit(end_c);
        }
      }
    }
  });
  // The memory cap, checked before any block is made (so the volume is unchanged when it throws).
  std::size_t missing = 0;
  for (int band = 0; band < bands; ++band) {
    for (const std::uint64_t key : band_keys[band]) missing += im.map.Find(key) == CellMap::kNone;
  }
  if (im.blocks.size() + missing > options_.max_blocks) {
    // Bands may list a block more than once: count the distinct new ones.
    CellMap fresh(missing);
    for (int band = 0; band < bands; ++band) {
      for (const std::uint64_t key : band_keys[band]) {
        if (im.map.Find(key) == CellMap::kNone) fresh.FindOrInsert(key, 0);
      }
    }
    if (im.blocks.size() + fresh.size() > options_.max_blocks) {
      throw OptionsError(fmt::format("TSDF of {:.3g} m voxels: this frame needs {} new blocks of 8^3 voxels, more than "
                                     "max_blocks = {} (~{:.1f} GiB) allows with the {} already made: the voxel is too "
                                     "small for the scene",
                                     options_.voxel_size, fresh.size(), options_.max_blocks,
                                     static_cast<double>(options_.max_blocks) * sizeof(Block) / (1 << 30), im.blocks.size()));
    }
  }
  std::vector<std::uint32_t> active;
  for (int band = 0; band < bands; ++band) {
    for (const std::uint64_t key : band_keys[band]) {
      const std::uint32_t id = im.FindOrAdd(key);
      if (im.last_frame[id] != frame) {
        im.last_frame[id] = frame;
        active.push_back(id);
      }
    }
  }

  // 2. Update every voxel of the active blocks by projecting it into the frame.
  const Eigen::Matrix3f Rcw = R.transpose();
  const Eigen::Vector3f tcw = -Rcw * t;
  const Eigen::Vector3f step_x = Rcw.col(0) * vs;
  const float max_w = options_.max_weight;
  const bool has_color = !color.empty();
  const float cols_f = static_cast<float>(depth.cols), rows_f = static_cast<float>(depth.rows);
  const bool has_mask = !mask.empty();
  ParallelFor(static_cast<int>(active.size()), options_.threads, [&](int begin, int end) {
    for (int k = begin; k < end; ++k) {
      Block& blk = *im.blocks[active[k]];
      const Eigen::Vector3i base = blk.coord * kB;
      for (int z = 0; z < kB; ++z) {
        for (int y = 0; y < kB; ++y) {
          const Eigen::Vector3f w0 = Eigen::Vector3f(base.x(), base.y() + y, base.z() + z) * vs;
          Eigen::Vector3f pc = Rcw * w0 + tcw;
          Voxel* vox = &blk.voxels[LocalIndex(0, y, z)];
          for (int x = 0; x < kB; ++x, pc += step_x, ++vox) {
            if (pc.z() <= 0) continue;
            const float inv_z = 1.0f / pc.z();
            // Nearest pixel: floor(x + 1/2), as a truncation once x + 1/2 is known to be
            // >= 0 (std::lround is a libm call per voxel, a third of this loop's time).
            const float fu = fx * pc.x() * inv_z + cx + 0.5f, fv = fy * pc.y() * inv_z + cy + 0.5f;
            if (!(fu >= 0 && fv >= 0 && fu < cols_f && fv < rows_f)) continue;
            const int u = static_cast<int>(fu), v = static_cast<int>(fv);
            const float d = depth.ptr<float>(v)[u];
            if (!(d >= zmin && d <= zmax) || (has_mask && mask.ptr<std::uint8_t>(v)[u] == 0)) continue;
            const float sdf = d - pc.z();
            if (sdf < -trunc) continue;  // far behind the surface: unknown
            const float tsdf = std::min(1.0f, sdf / trunc);
            const float w = vox->weight;
            const float nw = w + 1.0f;
            const float inv_nw = 1.0f / nw;  // one division for the four running means
            vox->tsdf = (vox->tsdf * w + tsdf) * inv_nw;
            if (has_color) {
              const std::uint8_t* bgr = color.ptr<std::uint8_t>(v) + 3 * u;
              vox->r = static_cast<std::uint8_t>((vox->r * w + bgr[2]) * inv_nw + 0.5f);
              vox->g = static_cast<std::uint8_t>((vox->g * w + bgr[1]) * inv_nw + 0.5f);
              vox->b = static_cast<std::uint8_t>((vox->b * w + bgr[0]) * inv_nw + 0.5f);
            }
            vox->weight = std::min(nw, max_w);
          }
        }
      }
    }
  }, 4);
}

TriangleMesh TsdfVolume::ExtractMesh() const {
  const Impl& im = *impl_;
  const int nb = static_cast<int>(im.blocks.size());
  const float vs = static_cast<float>(options_.voxel_size);
  // Neighbour blocks (+x, +y, +z combinations) of every block; index = dx | dy << 1 | dz << 2.
  std::vector<std::array<const Block*, 8>> nbr(nb);
  ParallelFor(nb, options_.threads, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      for (int o = 0; o < 8; ++o) {
        nbr[i][o] = o == 0 ? im.blocks[i].get()
                           : im.Find(im.blocks[i]->coord + Eigen::Vector3i(o & 1, (o >> 1) & 1, (o >> 2) & 1));
      }
    }
  }, 64);
  auto voxel_at = [&](int bi, int x, int y, int z) -> const Voxel* {
    const int o = (x >= kB) | ((y >= kB) << 1) | ((z >= kB) << 2);
    const Block* b = nbr[bi][o];
    if (!b) return nullptr;
    return &b->voxels[LocalIndex(x & (kB - 1), y & (kB - 1), z & (kB - 1))];
  };

  // Pass 1: a vertex on each edge (voxel -> +axis neighbour) where the sign changes.
  struct BlockVerts {
    std::vector<std::pair<std::uint16_t, std::uint32_t>> edge_to_vertex;  // (voxel*3+axis, local id), sorted
    std::vector<Eigen::Vector3f> pos;
    std::vector<Rgb> col;
  };
  std::vector<BlockVerts> verts(nb);
  ParallelFor(nb, options_.threads, [&](int begin, int end) {
    for (int bi = begin; bi < end; ++bi) {
      BlockVerts& bv = verts[bi];
      const Eigen::Vector3i base = im.blocks[bi]->coord * kB;
      for (int z = 0; z < kB; ++z) {
        for (int y = 0; y < kB; ++y) {
          for (int x = 0; x < kB; ++x) {
            const Voxel& a = im.blocks[bi]->voxels[LocalIndex(x, y, z)];
            if (a.weight <= 0) continue;
            for (int axis = 0; axis < 3; ++axis) {
              const Voxel* b = voxel_at(bi, x + (axis == 0), y + (axis == 1), z + (axis == 2));
              if (!b || b->weight <= 0 || ((a.tsdf < 0) == (b->tsdf < 0))) continue;
              const float s = a.tsdf / (a.tsdf - b->tsdf);
              Eigen::Vector3f p(base.x() + x, base.y() + y, base.z() + z);
              p[axis] += s;
              bv.edge_to_vertex.emplace_back(static_cast<std::uint16_t>(LocalIndex(x, y, z) * 3 + axis),
                                             static_cast<std::uint32_t>(bv.pos.size()));
              bv.pos.push_back(p * vs);
              auto mix = [s](std::uint8_t u, std::uint8_t w) {
                return static_cast<std::uint8_t>(std::lround(u + (static_cast<float>(w) - u) * s));
              };
              bv.col.push_back({mix(a.r, b->r), mix(a.g, b->g), mix(a.b, b->b)});
            }
          }
        }
      }
    }
  }, 16);
  std::vector<std::uint32_t> offset(nb + 1, 0);
  for (int bi = 0; bi < nb; ++bi) offset[bi + 1] = offset[bi] + static_cast<std::uint32_t>(verts[bi].pos.size());
  std::vector<const Block*> block_ptrs(nb);
  CellMap block_index(nb);
  for (int bi = 0; bi < nb; ++bi) block_index.FindOrInsert(
      PackCell(im.blocks[bi]->coord.x(), im.blocks[bi]->coord.y(), im.blocks[bi]->coord.z()), bi);
  auto vertex_of = [&](int bi, int x, int y, int z, int axis) -> std::int64_t {
    int target = bi;
    if (x >= kB || y >= kB || z >= kB) {
      const Eigen::Vector3i c = im.blocks[bi]->coord + Eigen::Vector3i(x >= kB, y >= kB, z >= kB);
      const std::uint32_t id = block_index.Find(PackCell(c.x(), c.y(), c.z()));
      if (id == CellMap::kNone) return -1;
      target = static_cast<int>(id);
    }
    const auto key = static_cast<std::uint16_t>(LocalIndex(x & (kB - 1), y & (kB - 1), z & (kB - 1)) * 3 + axis);
    const auto& e2v = verts[target].edge_to_vertex;
    auto it = std::lower_bound(e2v.begin(), e2v.end(), std::pair<std::uint16_t, std::uint32_t>{key, 0});
    if (it == e2v.end() || it->first != key) return -1;
    return static_cast<std::int64_t>(offset[target]) + it->second;
  };

  // Pass 2: triangles of every cube whose 8 corners are observed.
  std::vector<std::vector<std::array<std::uint32_t, 3>>> tris(nb);
  ParallelFor(nb, options_.threads, [&](int begin, int end) {
    for (int bi = begin; bi < end; ++bi) {
      for (int z = 0; z < kB; ++z) {
        for (int y = 0; y < kB; ++y) {
          for (int x = 0; x < kB; ++x) {
            int ci = 0;
            bool ok = true;
            for (int c = 0; c < 8 && ok; ++c) {
              const Voxel* v = voxel_at(bi, x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
              if (!v || v->weight <= 0) ok = false;
              else if (v->tsdf < 0) ci |= 1 << c;
            }
            if (!ok || ci == 0 || ci == 255) continue;
            for (const auto& t : mc::CaseTriangles(ci)) {
              std::array<std::uint32_t, 3> tri;
              bool valid = true;
              for (int k = 0; k < 3; ++k) {
                const int c0 = mc::kEdgeCorners[t[k]][0];
                const std::int64_t id = vertex_of(bi, x + (c0 & 1), y + ((c0 >> 1) & 1), z + ((c0 >> 2) & 1),
                                                  mc::kEdgeAxis[t[k]]);
                if (id < 0) valid = false;
                tri[k] = static_cast<std::uint32_t>(id);
              }
              if (valid) tris[bi].push_back(tri);
            }
          }
        }
      }
    }
  }, 16);

  TriangleMesh mesh;
  mesh.vertices.reserve(offset[nb]);
  mesh.colors.reserve(offset[nb]);
  for (const auto& bv : verts) {
    mesh.vertices.insert(mesh.vertices.end(), bv.pos.begin(), bv.pos.end());
    mesh.colors.insert(mesh.colors.end(), bv.col.begin(), bv.col.end());
  }
  std::size_t nt = 0;
  for (const auto& t : tris) nt += t.size();
  mesh.triangles.reserve(nt);
  for (const auto& t : tris) mesh.triangles.insert(mesh.triangles.end(), t.begin(), t.end());
  // Marching cubes orients triangles towards positive distance (free space): keep that.
  mesh.ComputeVertexNormals();
  return mesh;
}

PointCloud TsdfVolume::ExtractPointCloud() const {
  return VerticesAsCloud(ExtractMesh());
}

}  // namespace vitrine::cloud
