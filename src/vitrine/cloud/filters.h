#pragma once
// Point cloud filters on a hashed uniform grid. Each one reproduces the result of
// the Open3D 0.16 call named beside it (tests compare them), only faster.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "vitrine/cloud/normals.h"  // EstimateNormals, declared beside its own file
#include "vitrine/cloud/point_cloud.h"

namespace vitrine::cloud {

struct VoxelDownsampleOptions {
  double voxel_size = 0.01;  // edge of a voxel (cloud units)
  int threads = 0;           // <= 0: all cores (the result does not depend on it)
  void Check() const;
};

// One point per occupied voxel: the centroid of its points, the rounded mean
// colour and the normalised mean normal. Voxels are anchored like Open3D's
// PointCloud::VoxelDownSample (grid origin = min bound - voxel/2, same floor in
// double precision) and each voxel's sums are added in point order as Open3D
// adds them, so the voxels and centroids are the same; points come out in order
// of each voxel's first point.
PointCloud VoxelDownsample(const PointCloud& cloud, const VoxelDownsampleOptions& options);

struct RadiusOutlierOptions {
  double radius = 0.05;    // search radius (cloud units)
  int min_neighbours = 16;  // a point is kept when more than this many points
                            // (itself included) lie strictly within `radius`
  int threads = 0;          // <= 0: all cores
  void Check() const;
};

// Indices (ascending) of the points kept by Open3D's
// PointCloud::RemoveRadiusOutliers(min_neighbours, radius).
std::vector<std::uint32_t> RadiusOutlierInliers(const PointCloud& cloud, const RadiusOutlierOptions& options);
// The kept points themselves (with their attributes).
PointCloud RemoveRadiusOutliers(const PointCloud& cloud, const RadiusOutlierOptions& options);


}  // namespace vitrine::cloud
