#pragma once
// Normal estimation as Open3D's PointCloud::EstimateNormals with KDTreeSearchParamHybrid:
// each point's `max_neighbours` nearest points within `radius`, the smallest eigenvector
// of their covariance (same closed-form solver as Open3D). Neighbours are found in a
// grid of z-sorted columns with AVX2 kernels where the CPU has them.
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "vitrine/cloud/point_cloud.h"

namespace vitrine::cloud {

struct NormalOptions {
  double radius = 0.05;  // neighbourhood: the `max_neighbours` nearest points within `radius`
  int max_neighbours = 30;  // (Open3D's KDTreeSearchParamHybrid(radius, max_nn))
  // When set, each normal is flipped to point towards this position (e.g. the
  // camera centre); otherwise its sign is arbitrary, as in Open3D.
  std::optional<Eigen::Vector3f> orient_towards;
  int threads = 0;
  // AVX2 neighbour kernels where the CPU has them (and VITRINE_NO_AVX2 is unset); the
  // result is the same either way.
  bool simd = true;
  void Check() const;
};

// Unit normals from the smallest eigenvector of each neighbourhood's covariance
// (Open3D's PointCloud::EstimateNormals); fewer than 3 neighbours gives (0, 0, 1).
std::vector<Eigen::Vector3f> EstimateNormals(const PointCloud& cloud, const NormalOptions& options);

}  // namespace vitrine::cloud
