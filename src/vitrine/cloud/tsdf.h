#pragma once
// Truncated signed distance fusion of depth frames with known poses (KinectFusion
// style) in hashed 8x8x8 voxel blocks that are allocated only near observed
// surfaces, and marching-cubes extraction of a vertex-coloured mesh.
#include <Eigen/Geometry>
#include <memory>
#include <opencv2/core.hpp>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud {

struct TsdfOptions {
  double voxel_size = 0.01;  // metres
  double truncation = 0.04;  // signed distances are clamped to +-truncation (metres)
  double min_depth = 0.1;    // depth samples outside [min_depth, max_depth] are ignored
  double max_depth = 4.0;
  float max_weight = 128;    // caps the running average so the map can still change
  int allocation_stride = 2;  // every n-th pixel (in u and v) casts a ray that allocates blocks
  int threads = 0;            // <= 0: all cores
  // Memory cap: a frame that would take the volume past this many blocks (8^3 voxels, ~6 KiB
  // each; the default ~1.5 GiB) throws OptionsError before allocating them (a voxel far too
  // small for the scene), instead of exhausting memory.
  std::size_t max_blocks = std::size_t{1} << 18;
  void Check() const;
};

class TsdfVolume {
 public:
  static constexpr int kBlockSize = 8;  // voxels per block edge

  explicit TsdfVolume(const TsdfOptions& options = {});
  ~TsdfVolume();
  TsdfVolume(TsdfVolume&&) noexcept;
  TsdfVolume& operator=(TsdfVolume&&) noexcept;

  // Fuses one depth frame (CV_32F metres, 0/non-finite = none) seen by `camera`
  // at `world_from_camera`. `color` (optional) is 8-bit BGR of the same size;
  // pixels where `mask` (optional, 8-bit) is 0 are ignored (e.g. people).
  void Integrate(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                 const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask = {});

  // Zero-level surface as a triangle mesh with vertex colours and normals
  // (counter-clockwise seen from the free-space side, normals towards it).
  TriangleMesh ExtractMesh() const;
  // Mesh vertices as a coloured cloud with normals.
  PointCloud ExtractPointCloud() const;

  // Signed distance (metres) at global voxel (i, j, k) (world position (i, j, k) * voxel_size),
  // or NaN when unobserved.
  float SignedDistance(const Eigen::Vector3i& voxel) const;

  std::size_t block_count() const;
  std::size_t MemoryBytes() const;
  const TsdfOptions& options() const { return options_; }

 private:
  struct Impl;
  TsdfOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine::cloud
