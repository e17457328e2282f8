#include "vitrine/cloud/poisson.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <Eigen/Eigenvalues>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>

#include "vitrine/cloud/filters.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {

void PoissonOptions::Check() const {
  ProblemList problems("Poisson options");
  problems.Require(depth >= 2 && depth <= 16, "depth must be in [2, 16] (Open3D refuses less)");
  problems.Require(scale >= 1 && std::isfinite(scale), "scale must be >= 1");
  problems.Require(density_quantile >= 0 && density_quantile < 1, "density_quantile must be in [0, 1)");
  problems.Require(normal_radius >= 0 && std::isfinite(normal_radius), "normal_radius must be >= 0 (0 = automatic)");
  problems.Require(normal_max_neighbours >= 3, "normal_max_neighbours must be >= 3");
  problems.Require(orient_neighbours >= 3, "orient_neighbours must be >= 3");
  problems.Require(!sensor_position || sensor_position->allFinite(), "sensor_position must be finite");
  problems.ThrowIfAny();
}

namespace {

open3d::geometry::PointCloud ToOpen3D(const PointCloud& cloud, const std::vector<Eigen::Vector3f>& normals) {
  open3d::geometry::PointCloud o;
  o.points_.reserve(cloud.size());
  for (const auto& p : cloud.points) o.points_.push_back(p.cast<double>());
  o.normals_.reserve(normals.size());
  for (const auto& n : normals) o.normals_.push_back(n.cast<double>());
  o.colors_.reserve(cloud.colors.size());
  for (const auto& c : cloud.colors) o.colors_.emplace_back(c.r / 255.0, c.g / 255.0, c.b / 255.0);
  return o;
}

std::uint8_t ToByte(double v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v * 255.0), 0l, 255l)); }

// The similarity p -> (p - centre) / scale that maps the cloud's bounding box into
// [-1/2, 1/2]^3 (scale = its longest side). Normals and Poisson are computed there: Open3D's
// Poisson works in float and divides by the box size, so coordinates near 1e38 overflow it and
// a box of zero size makes it crash; in the unit frame any finite cloud is well conditioned.
struct UnitFrame {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 1;
  Eigen::Vector3d ToUnit(const Eigen::Vector3f& p) const { return (p.cast<double>() - centre) / scale; }
  Eigen::Vector3d FromUnit(const Eigen::Vector3d& p) const { return p * scale + centre; }
};

// Checks that a surface can be fitted to `cloud` (finite, at least 3 points, not all
// coincident, not all on one line) and returns its unit frame.
UnitFrame CheckSurfaceCloud(const PointCloud& cloud, const char* what) {
  cloud.Check("cloud");
  if (cloud.size() < 3) throw InputError("cloud", fmt::format("{} points: too few for {}", cloud.size(), what));
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& p : cloud.points) {
    lo = lo.cwiseMin(p.cast<double>());
    hi = hi.cwiseMax(p.cast<double>());
  }
  UnitFrame f;
  f.centre = 0.5 * (lo + hi);
  f.scale = (hi - lo).maxCoeff();
  if (!(f.scale > 0)) {
    throw InputError("cloud", fmt::format("all {} points coincide: no surface to reconstruct", cloud.size()));
  }
  // Collinear points (two distinct positions included) span no surface: the normals are undefined.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : cloud.points) mean += f.ToUnit(p);
  mean /= static_cast<double>(cloud.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : cloud.points) {
    const Eigen::Vector3d d = f.ToUnit(p) - mean;
    cov += d * d.transpose();
  }
  const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov, Eigen::EigenvaluesOnly).eigenvalues();
  if (!(ev[1] > 1e-12 * ev[2])) {
    throw InputError("cloud", fmt::format("all {} points lie on one line: no surface to reconstruct", cloud.size()));
  }
  return f;
}

PointCloud ToUnitFrame(const PointCloud& cloud, const UnitFrame& f) {
  PointCloud unit = cloud;
  for (auto& p : unit.points) p = f.ToUnit(p).cast<float>();
  return unit;
}

PoissonOptions OptionsInUnitFrame(const PoissonOptions& options, const UnitFrame& f) {
  PoissonOptions o = options;
  o.normal_radius = options.normal_radius / f.scale;
  if (options.sensor_position) o.sensor_position = f.ToUnit(*options.sensor_position).cast<float>();
  return o;
}

// EstimateOrientedNormals of a cloud already in its unit frame.
std::vector<Eigen::Vector3f> EstimateOrientedNormalsUnit(const PointCloud& cloud, const PoissonOptions& options,
                                                         double* radius_used) {
  double radius = options.normal_radius;
  if (radius <= 0) {
    // 4 x the typical spacing holds ~50 samples of a uniformly sampled surface, so the
    // max_neighbours nearest (30) are all within it: the fit is local but well-conditioned.
    open3d::geometry::PointCloud o = ToOpen3D(cloud, {});
    std::vector<double> nn = o.ComputeNearestNeighborDistance();
    std::nth_element(nn.begin(), nn.begin() + nn.size() / 2, nn.end());
    double spacing = nn[nn.size() / 2];
    if (!(spacing > 0)) {  // duplicated points: fall back on the spacing of a surface sampling of the box
      const Bounds b = cloud.ComputeBounds();
      spacing = (b.max - b.min).norm() / std::sqrt(static_cast<double>(cloud.size()));
    }
    if (!(spacing > 0)) throw InputError("cloud", "all points coincide: no surface to reconstruct");
    radius = 4 * spacing;
  }
  if (radius_used) *radius_used = radius;
  NormalOptions no;
  no.radius = radius;
  no.max_neighbours = options.normal_max_neighbours;
  no.orient_towards = options.sensor_position;
  no.threads = options.threads;
  std::vector<Eigen::Vector3f> normals = EstimateNormals(cloud, no);
  if (options.sensor_position) return normals;

  open3d::geometry::PointCloud o = ToOpen3D(cloud, normals);
  o.OrientNormalsConsistentTangentPlane(static_cast<std::size_t>(options.orient_neighbours));
  // The propagation makes the signs agree with each other, not with the outside: flip all
  // when most normals point towards the centroid.
  const Eigen::Vector3d centroid = o.GetCenter();
  double outward = 0;
  for (std::size_t i = 0; i < o.points_.size(); ++i) outward += (o.points_[i] - centroid).dot(o.normals_[i]) > 0 ? 1 : -1;
  const float sign = outward < 0 ? -1.0f : 1.0f;
  for (std::size_t i = 0; i < normals.size(); ++i) normals[i] = sign * o.normals_[i].cast<float>();
  return normals;
}

}  // namespace

std::vector<Eigen::Vector3f> EstimateOrientedNormals(const PointCloud& cloud, const PoissonOptions& options,
                                                     double* radius_used) {
  options.Check();
  const UnitFrame f = CheckSurfaceCloud(cloud, "normals");
  double unit_radius = 0;
  std::vector<Eigen::Vector3f> normals =
      EstimateOrientedNormalsUnit(ToUnitFrame(cloud, f), OptionsInUnitFrame(options, f), &unit_radius);
  if (radius_used) *radius_used = unit_radius * f.scale;
  return normals;
}

TriangleMesh PoissonReconstruct(const PointCloud& input, const PoissonOptions& input_options, PoissonStats* stats) {
  input_options.Check();
  const UnitFrame frame = CheckSurfaceCloud(input, "a surface");
  const PointCloud cloud = ToUnitFrame(input, frame);
  const PoissonOptions options = OptionsInUnitFrame(input_options, frame);
  PoissonStats st;
  std::vector<Eigen::Vector3f> normals;
  if (cloud.HasNormals() && !options.estimate_normals) {
    normals = cloud.normals;
    for (std::size_t i = 0; i < normals.size(); ++i) {
      // Poisson takes the normals as the gradient of the indicator function: a zero or NaN one
      // would silently punch holes, so refuse it.
      if (!(normals[i].norm() > 1e-6f) || !normals[i].allFinite()) {
        throw InputError("cloud", fmt::format("point {} has a zero or non-finite normal (re-estimate the normals)", i));
      }
    }
  } else {
    normals = EstimateOrientedNormalsUnit(cloud, options, &st.normal_radius);
    st.normal_radius *= frame.scale;
    st.estimated_normals = true;
  }

  const open3d::geometry::PointCloud o = ToOpen3D(cloud, normals);
  auto [o3d_mesh, densities] = open3d::geometry::TriangleMesh::CreateFromPointCloudPoisson(
      o, static_cast<std::size_t>(options.depth), 0.0f, static_cast<float>(options.scale), options.linear_fit,
      options.threads > 0 ? options.threads : -1);
  if (!o3d_mesh || o3d_mesh->triangles_.empty()) throw InputError("cloud", "Poisson reconstruction gave no surface");
  st.poisson_vertices = o3d_mesh->vertices_.size();
  if (options.density_quantile > 0 && densities.size() == o3d_mesh->vertices_.size()) {
    std::vector<double> sorted = densities;
    const std::size_t k = static_cast<std::size_t>(options.density_quantile * static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    st.density_threshold = sorted[k];
    std::vector<bool> remove(densities.size());
    for (std::size_t i = 0; i < densities.size(); ++i) remove[i] = densities[i] < st.density_threshold;
    st.removed_vertices = static_cast<std::size_t>(std::count(remove.begin(), remove.end(), true));
    o3d_mesh->RemoveVerticesByMask(remove);
  }
  if (o3d_mesh->triangles_.empty()) throw InputError("cloud", "no triangles left after the density trimming");

  TriangleMesh mesh;
  mesh.vertices.reserve(o3d_mesh->vertices_.size());
  for (const auto& v : o3d_mesh->vertices_) mesh.vertices.push_back(v.cast<float>());
  if (cloud.HasColors() && o3d_mesh->vertex_colors_.size() == o3d_mesh->vertices_.size()) {
    mesh.colors.reserve(mesh.vertices.size());
    for (const auto& c : o3d_mesh->vertex_colors_) mesh.colors.push_back({ToByte(c.x()), ToByte(c.y()), ToByte(c.z())});
  }
  mesh.triangles.reserve(o3d_mesh->triangles_.size());
  for (const auto& t : o3d_mesh->triangles_) {
    mesh.triangles.push_back({static_cast<std::uint32_t>(t.x()), static_cast<std::uint32_t>(t.y()),
                              static_cast<std::uint32_t>(t.z())});
  }
  // Our own area-weighted normals, consistent with the triangle winding the writers export,
  // computed in the unit frame (products of huge coordinates would overflow float), then the
  // vertices go back to the cloud's frame.
  mesh.ComputeVertexNormals();
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    mesh.vertices[i] = frame.FromUnit(o3d_mesh->vertices_[i]).cast<float>();
  }
  mesh.Check("Poisson mesh");
  if (stats) *stats = st;
  return mesh;
}

}  // namespace vitrine::cloud
