#include "vitrine/cloud/point_cloud.h"

#include <fmt/format.h>

#include <Eigen/Geometry>

#include "vitrine/core/error.h"

namespace vitrine::cloud {

void PointCloud::Reserve(std::size_t n) {
  points.reserve(n);
  colors.reserve(n);
  normals.reserve(n);
}

void PointCloud::Append(const PointCloud& other) {
  if (other.empty()) return;
  const bool was_empty = empty();
  const bool keep_colors = was_empty ? other.HasColors() : HasColors() && other.HasColors();
  const bool keep_normals = was_empty ? other.HasNormals() : HasNormals() && other.HasNormals();
  points.insert(points.end(), other.points.begin(), other.points.end());
  if (keep_colors) {
    colors.insert(colors.end(), other.colors.begin(), other.colors.end());
  } else {
    colors.clear();
  }
  if (keep_normals) {
    normals.insert(normals.end(), other.normals.begin(), other.normals.end());
  } else {
    normals.clear();
  }
}

PointCloud PointCloud::Select(const std::vector<std::uint32_t>& indices) const {
  PointCloud out;
  out.points.reserve(indices.size());
  for (auto i : indices) out.points.push_back(points.at(i));
  if (HasColors()) {
    out.colors.reserve(indices.size());
    for (auto i : indices) out.colors.push_back(colors[i]);
  }
  if (HasNormals()) {
    out.normals.reserve(indices.size());
    for (auto i : indices) out.normals.push_back(normals[i]);
  }
  return out;
}

Bounds PointCloud::ComputeBounds() const {
  Bounds b;
  for (const auto& p : points) b.Add(p);
  return b;
}

void PointCloud::Check(const std::string& what) const {
  if (!colors.empty() && colors.size() != points.size()) {
    throw InputError(what, fmt::format("{} colours for {} points", colors.size(), points.size()));
  }
  if (!normals.empty() && normals.size() != points.size()) {
    throw InputError(what, fmt::format("{} normals for {} points", normals.size(), points.size()));
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) throw InputError(what, fmt::format("point {} is not finite", i));
  }
}

void TriangleMesh::ComputeVertexNormals() {
  std::vector<Eigen::Vector3f> acc(vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& t : triangles) {
    const Eigen::Vector3f n = (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]);
    for (int k = 0; k < 3; ++k) acc[t[k]] += n;  // |n| = 2 area: area weighting
  }
  for (auto& n : acc) {
    const float len = n.norm();
    n = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f(0, 0, 1);
  }
  normals = std::move(acc);
}

Bounds TriangleMesh::ComputeBounds() const {
  Bounds b;
  for (const auto& p : vertices) b.Add(p);
  return b;
}

void TriangleMesh::Check(const std::string& what) const {
  if (!colors.empty() && colors.size() != vertices.size()) {
    throw InputError(what, fmt::format("{} colours for {} vertices", colors.size(), vertices.size()));
  }
  if (!normals.empty() && normals.size() != vertices.size()) {
    throw InputError(what, fmt::format("{} normals for {} vertices", normals.size(), vertices.size()));
  }
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    if (!vertices[i].allFinite()) throw InputError(what, fmt::format("vertex {} is not finite", i));
  }
  for (std::size_t i = 0; i < triangles.size(); ++i) {
    for (auto v : triangles[i]) {
      if (v >= vertices.size()) {
        throw InputError(what, fmt::format("triangle {} uses vertex {} of {}", i, v, vertices.size()));
      }
    }
  }
}

PointCloud VerticesAsCloud(TriangleMesh mesh) {
  PointCloud cloud;
  cloud.points = std::move(mesh.vertices);
  cloud.colors = std::move(mesh.colors);
  cloud.normals = std::move(mesh.normals);
  return cloud;
}

}  // namespace vitrine::cloud
