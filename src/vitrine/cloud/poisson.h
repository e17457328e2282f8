#pragma once
// Screened Poisson surface reconstruction of a cloud with oriented normals (Kazhdan & Hoppe
// 2013, through Open3D 0.16's TriangleMesh::CreateFromPointCloudPoisson), then trimming of
// the low-density vertices that Poisson invents far from the samples (the "balloon" that
// closes open scans). Vertex colours are interpolated from the cloud's colours.
#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <vector>

#include "vitrine/cloud/point_cloud.h"

namespace vitrine::cloud {

struct PoissonOptions {
  int depth = 8;             // octree depth in [2, 16]: a grid of at most 2^depth cells along the longest side
  double scale = 1.1;        // reconstruction cube / bounding cube of the cloud
  bool linear_fit = false;   // place iso-vertices by linear interpolation (smoother, Open3D's option)
  // Vertices whose Poisson density (octree depth of the samples around them) lies below this
  // quantile of all densities are removed with their triangles; 0 keeps everything.
  double density_quantile = 0.02;

  // Normals. The cloud's own normals are used (assumed oriented) unless it has none or
  // `estimate_normals` is set; then cloud::EstimateNormals computes them and they are oriented:
  // towards `sensor_position` when given, else by Open3D's OrientNormalsConsistentTangentPlane
  // (Hoppe's MST propagation) followed by one global flip so that most point away from the
  // centroid (right for objects scanned from outside; give the sensor position for rooms).
  bool estimate_normals = false;
  double normal_radius = 0;  // 0: 4 x the median nearest-neighbour spacing
  int normal_max_neighbours = 30;
  int orient_neighbours = 16;  // k of the tangent-plane graph
  std::optional<Eigen::Vector3f> sensor_position;

  int threads = 0;  // <= 0: all cores
  void Check() const;
};

struct PoissonStats {
  bool estimated_normals = false;
  double normal_radius = 0;          // the radius used when normals were estimated
  std::size_t poisson_vertices = 0;  // before trimming
  std::size_t removed_vertices = 0;  // by the density quantile
  double density_threshold = 0;
};

// Throws InputError for a cloud with fewer than 3 points or with zero-length given normals.
TriangleMesh PoissonReconstruct(const PointCloud& cloud, const PoissonOptions& options,
                                PoissonStats* stats = nullptr);

// The normals PoissonReconstruct would use for a cloud without normals (estimated and
// oriented as described above); `radius_used` receives the neighbourhood radius.
std::vector<Eigen::Vector3f> EstimateOrientedNormals(const PointCloud& cloud, const PoissonOptions& options,
                                                     double* radius_used = nullptr);

}  // namespace vitrine::cloud
