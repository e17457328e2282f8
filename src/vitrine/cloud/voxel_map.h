#pragma once
// Incremental point maps with bounded memory: a high-resolution local map around
// the current keyframe and a low-resolution global map over everything seen.
//
// Each map is a hash of voxels holding a running centroid (to 1/65536 of the voxel
// edge), mean colour and hit / miss counts, 16 bytes a voxel, so memory grows with the volume observed, never with the number
// of frames. Moving objects are kept out twice over: pixels under a person mask
// never enter, and voxels that later frames see through (the measured depth around
// the voxel's pixel is clearly behind it, beyond the depth noise) collect misses and
// are removed once misses outweigh hits and have been seen several times.
//
// Voxels live in hashed 4x4x4 blocks. A frame's points, in pixel order, are first summed
// over runs of consecutive points in one voxel (neighbouring pixels), then the runs of one
// voxel within a band of rows are summed and filed by the half of the blocks their block
// is in; two threads then update the two halves side by side, each sum updating its voxel
// once. LocalGlobalMap builds both maps' runs while back-projecting, in parallel over
// bands of rows, without storing the frame's points. Results do not depend on the thread
// count.
#include <Eigen/Geometry>
#include <memory>
#include <opencv2/core.hpp>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud {

namespace detail {
class RunBuffer;  // runs of consecutive points of one voxel, summed (voxel_map.cc)
class RunMerger;  // sums the runs of one voxel in a band, finds their blocks
}

struct VoxelMapOptions {
  double voxel_size = 0.01;     // metres
  // A voxel counts as seen free when every depth sample in the free_window block of its
  // centre's pixel and the eight blocks around it is farther than the voxel's far side
  // (its centre's depth + half its diagonal) by max(free_margin, noise_sigmas * sigma(z)), with
  // sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m (Kinect-type depth noise, Nguyen et al. 2012).
  double free_margin = 0.05;
  double noise_sigmas = 3.0;
  int free_window = 4;          // the pooling block (pixels, square); also the ray sampling step
  int min_hits = 1;             // voxels with fewer hits are not output
  int min_misses = 2;           // a voxel must be seen free at least this often before removal
  // Hit/miss counts saturate here, and a voxel's centroid and colour stand for at most
  // this many points of earlier frames: old evidence stays revisable. At most 255.
  int max_count = 255;
  double miss_ratio = 1.0;      // removed when misses > miss_ratio * hits
  // Memory cap: inserting points that need more blocks (4x4x4 voxels, ~1 KiB each) throws
  // OptionsError (a voxel far too small for the scene) instead of exhausting memory.
  std::size_t max_blocks = std::size_t{1} << 20;
  void Check() const;
};

// A depth frame pooled for the free-space test into window x window blocks, each keeping
// the nearest sample of itself and its eight neighbouring blocks (0 when any of those
// samples is missing or masked): a voxel is tested at its cell's centre, and the cell may
// reach about a block past the block of the centre's pixel.
struct PooledDepth {
  cv::Mat nearest;  // CV_32F, (rows / window) x (cols / window); rows padded by 3 floats (a view into `storage`)
  int window = 1;
  cv::Mat blocks, storage;  // each block's own nearest sample (before the spread); nearest's padded rows
};
// Throws InputError for a depth map that is not CV_32F or a mask of another size/type.
void PoolDepth(const cv::Mat& depth, const cv::Mat& mask, int window, PooledDepth& out);

class VoxelMap {
 public:
  explicit VoxelMap(const VoxelMapOptions& options = {});
  ~VoxelMap();
  VoxelMap(VoxelMap&&) noexcept;
  VoxelMap& operator=(VoxelMap&&) noexcept;

  // Adds world points (with optional colours, same count) seen in one frame: each
  // voxel they touch gains one hit.
  void Insert(const std::vector<Eigen::Vector3f>& points, const std::vector<Rgb>& colors);
  // Free-space test of every voxel against a depth frame (CV_32F metres): voxels
  // seen through collect a miss. Pixels where `mask` is 0 are ignored (a person in
  // front does not make voxels free). With `after_insert`, the voxels the last Insert
  // hit are not tested: call it so after inserting the same frame's points (what a frame
  // sees occupied it does not also see through, and those voxels are most of what is in
  // view). Returns the number of voxels removed.
  std::size_t CarveFreeSpace(const cv::Mat& depth, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera,
                             const cv::Mat& mask = {}, bool after_insert = false);
  // The same with the frame already pooled (pooled.window is used instead of
  // options().free_window), so several maps can share one pooling.
  std::size_t CarveFreeSpace(const PooledDepth& pooled, const PinholeCamera& camera,
                             const Eigen::Isometry3d& world_from_camera, bool after_insert = false);
  // Drops voxels farther than `radius` from `centre`; returns how many.
  std::size_t KeepWithin(const Eigen::Vector3f& centre, double radius);

  PointCloud ToPointCloud() const;
  std::size_t size() const;
  std::size_t MemoryBytes() const;
  const VoxelMapOptions& options() const { return options_; }

 private:
  friend class LocalGlobalMap;
  // Sums the runs of each voxel and looks up their blocks (read only: several threads may
  // call it at once, each with its own merger).
  void PrepareRuns(detail::RunBuffer& runs, detail::RunMerger& merger) const;
  // Adds the runs of the lists (prepared by PrepareRuns since the map last
  // changed), in order, as the points of one frame; up to `threads` threads (0: all).
  void InsertRuns(std::vector<detail::RunBuffer>& lists, int threads);
  // InsertRuns in steps, so that several maps can share one parallel loop: BeginInsert
  // (one thread) starts the frame and makes missing blocks; InsertPart for parts 0 and 1
  // (side by side, each owns half of the blocks) returns the voxels it added; EndInsert
  // takes their sum.
  void BeginInsert(std::vector<detail::RunBuffer>& lists);
  std::size_t InsertPart(const std::vector<detail::RunBuffer>& lists, int part);
  void EndInsert(std::size_t added_voxels);

  class FreeSpaceTest;  // CarveFreeSpace in pieces, for several maps in one parallel loop

  struct Impl;
  VoxelMapOptions options_;
  std::unique_ptr<Impl> impl_;
};

struct LocalGlobalMapOptions {
  VoxelMapOptions local{.voxel_size = 0.01};
  VoxelMapOptions global{.voxel_size = 0.05};
  double local_radius = 3.0;        // metres around the current keyframe kept at high resolution
  double keyframe_distance = 0.3;   // a new keyframe when the camera moved this far (metres)
  double keyframe_angle_deg = 15;   // ... or turned this much
  double min_depth = 0.1, max_depth = 4.0;
  int stride = 1;                   // pixel stride of the back-projection
  // The global map takes every global_stride-th of those pixels (in u and v): its coarse
  // voxels still get many points each (a 5 cm voxel spans 6 pixels at 4 m).
  int global_stride = 2;
  bool carve_free_space = true;
  void Check() const;
};

// Seconds spent per stage of AddFrame, summed over frames.
struct MapTimings {
  double backproject = 0;   // depth -> runs summed per voxel (and the depth pooled for the free-space test)
  double carve_local = 0, carve_global = 0;    // free-space tests
  double insert_local = 0, insert_global = 0;  // the maps' updates from the frame's points
  double keyframe = 0;      // local-map cropping at new keyframes
  double total() const { return backproject + carve_local + carve_global + insert_local + insert_global + keyframe; }
};

struct MapStats {
  std::size_t frames = 0, keyframes = 0, local_voxels = 0, global_voxels = 0, memory_bytes = 0;
  std::size_t removed_free = 0;  // voxels removed as seen-through (moving objects)
  MapTimings seconds;
};

class LocalGlobalMap {
 public:
  explicit LocalGlobalMap(const LocalGlobalMapOptions& options = {});
  ~LocalGlobalMap();
  LocalGlobalMap(LocalGlobalMap&&) noexcept;
  LocalGlobalMap& operator=(LocalGlobalMap&&) noexcept;

  // Adds a depth frame (CV_32F metres) with optional colour (8-bit BGR) and person
  // mask (8-bit, 0 = person / ignore) at a known pose.
  void AddFrame(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                const Eigen::Isometry3d& world_from_camera, const cv::Mat& mask = {});

  const VoxelMap& local() const { return local_; }
  const VoxelMap& global() const { return global_; }
  const Eigen::Isometry3d& keyframe() const { return keyframe_; }
  MapStats stats() const;

 private:
  LocalGlobalMapOptions options_;
  VoxelMap local_, global_;
  Eigen::Isometry3d keyframe_ = Eigen::Isometry3d::Identity();
  MapStats stats_;
  struct Scratch;  // per-frame buffers, reused between frames (no per-frame allocation)
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace vitrine::cloud
