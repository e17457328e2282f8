#pragma once
// Coloured point clouds and triangle meshes: plain values, float positions
// (metres unless stated), 8-bit RGB colours, optional unit normals.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace vitrine::cloud {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  friend bool operator==(const Rgb&, const Rgb&) = default;
};

// Axis-aligned bounds; empty() when nothing was added.
struct Bounds {
  Eigen::Vector3f min = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  Eigen::Vector3f max = Eigen::Vector3f::Constant(-std::numeric_limits<float>::infinity());
  bool empty() const { return !(min.x() <= max.x()); }
  void Add(const Eigen::Vector3f& p) { min = min.cwiseMin(p); max = max.cwiseMax(p); }
};

struct PointCloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<Rgb> colors;              // empty, or one per point
  std::vector<Eigen::Vector3f> normals;  // empty, or one per point

  std::size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool HasColors() const { return !colors.empty(); }
  bool HasNormals() const { return !normals.empty(); }
  void Reserve(std::size_t n);
  // Appends `other`; attributes present in only one of the clouds are dropped
  // unless this cloud is empty (then it takes other's attributes).
  void Append(const PointCloud& other);
  // Keeps the points whose index is listed (ascending or not), in that order.
  PointCloud Select(const std::vector<std::uint32_t>& indices) const;
  Bounds ComputeBounds() const;
  // Throws InputError naming `what` when attribute sizes disagree or a position is not finite.
  void Check(const std::string& what = "point cloud") const;
};

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Rgb> colors;               // empty, or one per vertex
  std::vector<Eigen::Vector3f> normals;  // empty, or one per vertex
  std::vector<std::array<std::uint32_t, 3>> triangles;  // counter-clockwise seen from outside

  bool empty() const { return triangles.empty(); }
  // Area-weighted vertex normals from the triangles (replaces `normals`).
  void ComputeVertexNormals();
  Bounds ComputeBounds() const;
  // Throws InputError naming `what` for out-of-range indices, size mismatches or non-finite vertices.
  void Check(const std::string& what = "mesh") const;
};

// The mesh's vertices (with their colours and normals) as a point cloud; the triangles are dropped.
PointCloud VerticesAsCloud(TriangleMesh mesh);

}  // namespace vitrine::cloud
