#include "vitrine/cloud/marching_cubes.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace vitrine::cloud::mc {
namespace {

Eigen::Vector3d CornerPos(int c) { return {double(c & 1), double((c >> 1) & 1), double((c >> 2) & 1)}; }

constexpr std::array<std::array<int, 2>, 12> MakeEdges() {
  std::array<std::array<int, 2>, 12> edges{};
  int e = 0;
  for (int axis = 0; axis < 3; ++axis) {
    for (int c = 0; c < 8; ++c) {
      if (c & (1 << axis)) continue;
      edges[e++] = {c, c | (1 << axis)};
    }
  }
  return edges;
}

int EdgeBetween(int a, int b) {
  for (int e = 0; e < 12; ++e) {
    if ((kEdgeCorners[e][0] == a && kEdgeCorners[e][1] == b) || (kEdgeCorners[e][0] == b && kEdgeCorners[e][1] == a))
      return e;
  }
  return -1;
}

// True when both edges lie on one face of the cube.
bool ShareFace(int e1, int e2) {
  const int corners[4] = {kEdgeCorners[e1][0], kEdgeCorners[e1][1], kEdgeCorners[e2][0], kEdgeCorners[e2][1]};
  for (int axis = 0; axis < 3; ++axis) {
    const int side = (corners[0] >> axis) & 1;
    bool same = true;
    for (int c : corners) same = same && ((c >> axis) & 1) == side;
    if (same) return true;
  }
  return false;
}

struct Table {
  std::array<std::vector<std::array<std::uint8_t, 3>>, 256> cases;

  Table() {
    // Faces: corners in counter-clockwise order seen from outside the cube.
    std::vector<std::array<int, 4>> faces;
    for (int axis = 0; axis < 3; ++axis) {
      for (int side = 0; side < 2; ++side) {
        Eigen::Vector3d n = Eigen::Vector3d::Zero();
        n[axis] = side ? 1 : -1;
        std::vector<int> corners;
        for (int c = 0; c < 8; ++c) {
          if (((c >> axis) & 1) == side) corners.push_back(c);
        }
        Eigen::Vector3d centre = Eigen::Vector3d::Zero();
        for (int c : corners) centre += CornerPos(c) / 4.0;
        Eigen::Vector3d u = Eigen::Vector3d::Zero();
        u[(axis + 1) % 3] = 1;
        const Eigen::Vector3d v = n.cross(u);  // u x v = n
        std::sort(corners.begin(), corners.end(), [&](int a, int b) {
          const Eigen::Vector3d da = CornerPos(a) - centre, db = CornerPos(b) - centre;
          return std::atan2(da.dot(v), da.dot(u)) < std::atan2(db.dot(v), db.dot(u));
        });
        faces.push_back({corners[0], corners[1], corners[2], corners[3]});
      }
    }
    for (int ci = 0; ci < 256; ++ci) {
      auto inside = [&](int c) { return (ci >> c) & 1; };
      std::array<int, 12> next;
      next.fill(-1);
      for (const auto& f : faces) {
        // Y crossings (outside -> inside going CCW) join the next X crossing (inside -> outside).
        for (int k = 0; k < 4; ++k) {
          const int a = f[k], b = f[(k + 1) % 4];
          if (inside(a) || !inside(b)) continue;  // not a Y crossing
          for (int j = 1; j < 4; ++j) {
            const int c = f[(k + j) % 4], d = f[(k + j + 1) % 4];
            if (inside(c) && !inside(d)) {
              next[EdgeBetween(a, b)] = EdgeBetween(c, d);
              break;
            }
          }
        }
      }
      std::array<bool, 12> used{};
      for (int start = 0; start < 12; ++start) {
        if (next[start] < 0 || used[start]) continue;
        std::vector<int> loop;
        for (int e = start; e >= 0 && !used[e]; e = next[e]) {
          used[e] = true;
          loop.push_back(e);
        }
        // Ear clipping that never adds a chord lying on a cube face: the neighbouring
        // cube could add the same chord, making the edge non-manifold.
        while (loop.size() > 3) {
          std::size_t ear = 0;
          for (std::size_t i = 0; i < loop.size(); ++i) {
            const int prev = loop[(i + loop.size() - 1) % loop.size()], nxt = loop[(i + 1) % loop.size()];
            if (!ShareFace(prev, nxt)) {
              ear = i;
              break;
            }
          }
          const std::size_t n = loop.size();
          cases[ci].push_back({static_cast<std::uint8_t>(loop[(ear + n - 1) % n]), static_cast<std::uint8_t>(loop[ear]),
                               static_cast<std::uint8_t>(loop[(ear + 1) % n])});
          loop.erase(loop.begin() + static_cast<std::ptrdiff_t>(ear));
        }
        if (loop.size() == 3) {
          cases[ci].push_back({static_cast<std::uint8_t>(loop[0]), static_cast<std::uint8_t>(loop[1]),
                               static_cast<std::uint8_t>(loop[2])});
        }
      }
    }
    // Orientation: for "corner 0 inside" the surface normal must point away from corner 0
    // (towards positive values); flip every case when the rule produced the opposite.
    const auto& t = cases[1].at(0);
    // Returns a Vector3d, not an Eigen expression that would refer to the destroyed CornerPos temporaries.
    auto mid = [](int e) -> Eigen::Vector3d { return (CornerPos(kEdgeCorners[e][0]) + CornerPos(kEdgeCorners[e][1])) / 2.0; };
    const Eigen::Vector3d nrm = (mid(t[1]) - mid(t[0])).cross(mid(t[2]) - mid(t[0]));
    if (nrm.dot(Eigen::Vector3d(1, 1, 1)) < 0) {
      for (auto& c : cases) {
        for (auto& tri : c) std::swap(tri[1], tri[2]);
      }
    }
  }
};

}  // namespace

constinit const std::array<std::array<int, 2>, 12> kEdgeCorners = MakeEdges();
const std::array<int, 12> kEdgeAxis = {0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2};

const std::vector<std::array<std::uint8_t, 3>>& CaseTriangles(int case_index) {
  static const Table table;
  return table.cases[case_index & 255];
}

}  // namespace vitrine::cloud::mc

namespace vitrine::cloud::mc {

void MarchDenseGrid(const std::vector<float>& values, int nx, int ny, int nz, std::vector<std::array<float, 3>>* vertices,
                    std::vector<std::array<std::uint32_t, 3>>* triangles) {
  auto at = [&](int x, int y, int z) { return values[x + nx * (y + static_cast<std::size_t>(ny) * z)]; };
  // Vertex id per (voxel, axis) edge.
  std::vector<std::int64_t> edge_vertex(static_cast<std::size_t>(nx) * ny * nz * 3, -1);
  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      for (int x = 0; x < nx; ++x) {
        const float a = at(x, y, z);
        if (std::isnan(a)) continue;
        for (int axis = 0; axis < 3; ++axis) {
          const int x1 = x + (axis == 0), y1 = y + (axis == 1), z1 = z + (axis == 2);
          if (x1 >= nx || y1 >= ny || z1 >= nz) continue;
          const float b = at(x1, y1, z1);
          if (std::isnan(b) || ((a < 0) == (b < 0))) continue;
          const float s = a / (a - b);
          std::array<float, 3> p{float(x), float(y), float(z)};
          p[axis] += s;
          edge_vertex[(x + nx * (y + static_cast<std::size_t>(ny) * z)) * 3 + axis] = vertices->size();
          vertices->push_back(p);
        }
      }
    }
  }
  for (int z = 0; z + 1 < nz; ++z) {
    for (int y = 0; y + 1 < ny; ++y) {
      for (int x = 0; x + 1 < nx; ++x) {
        int ci = 0;
        bool ok = true;
        for (int c = 0; c < 8; ++c) {
          const float v = at(x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
          if (std::isnan(v)) ok = false;
          else if (v < 0) ci |= 1 << c;
        }
        if (!ok) continue;
        for (const auto& t : CaseTriangles(ci)) {
          std::array<std::uint32_t, 3> tri;
          for (int k = 0; k < 3; ++k) {
            const int c0 = kEdgeCorners[t[k]][0];
            const std::size_t v = (x + (c0 & 1)) + nx * ((y + ((c0 >> 1) & 1)) + static_cast<std::size_t>(ny) * (z + ((c0 >> 2) & 1)));
            tri[k] = static_cast<std::uint32_t>(edge_vertex[v * 3 + kEdgeAxis[t[k]]]);
          }
          triangles->push_back(tri);
        }
      }
    }
  }
}

}  // namespace vitrine::cloud::mc
