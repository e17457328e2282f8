#pragma once
// Test helpers for the texture atlas tests (header only): a box on a ground plane whose
// surfaces carry a known procedural colour, triangulated coarsely (10 cm cells: vertex
// colours cannot hold the 8 cm pattern), and an exact renderer of it into pinhole views.
#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud::test {

// RGB 0..255 at a world point: a smooth checkerboard (8 cm) in red, stripes in green and
// a height ramp in blue; defined everywhere so every face of the box shows a pattern.
inline Eigen::Vector3f ProceduralColor(const Eigen::Vector3f& p) {
  constexpr float kTwoPi = 6.2831853f;
  const float checker = std::sin(kTwoPi * (p.x() + p.z()) / 0.08f) * std::sin(kTwoPi * (p.y() + p.z()) / 0.08f);
  const float stripes = std::sin(kTwoPi * (p.x() - p.y() + p.z()) / 0.11f);
  const float ramp = std::clamp(p.z() / 0.4f, 0.0f, 1.0f);
  return {128 + 110 * checker, 128 + 90 * stripes, 40 + 150 * ramp + 40 * std::cos(kTwoPi * p.x() / 0.17f)};
}

inline Rgb ToRgb(const Eigen::Vector3f& c) {
  auto q = [](float v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L)); };
  return {q(c.x()), q(c.y()), q(c.z())};
}

// A grid of nu x nv cells from `origin` along u and v; counter-clockwise seen from u x v.
inline void AddGrid(TriangleMesh& m, const Eigen::Vector3f& origin, const Eigen::Vector3f& u, const Eigen::Vector3f& v,
                    int nu, int nv) {
  const auto base = static_cast<std::uint32_t>(m.vertices.size());
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i <= nu; ++i) {
      m.vertices.push_back(origin + u * (static_cast<float>(i) / nu) + v * (static_cast<float>(j) / nv));
    }
  }
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const std::uint32_t a = base + j * (nu + 1) + i, b = a + 1, c = a + nu + 1, d = c + 1;
      m.triangles.push_back({a, b, d});
      m.triangles.push_back({a, d, c});
    }
  }
}

// Ground [-1, 1]^2 at z = 0 and a box [-0.3, 0.3] x [-0.2, 0.2] x [0, 0.4] standing on it
// (bottom face included: no camera sees it; the box's footprint lies on ground cell borders,
// so the ground cells under it are entirely hidden). Vertex colours = the pattern at the vertex.
inline TriangleMesh BoxScene() {
  TriangleMesh m;
  AddGrid(m, {-1, -1, 0}, {2, 0, 0}, {0, 2, 0}, 20, 20);
  const float x0 = -0.3f, x1 = 0.3f, y0 = -0.2f, y1 = 0.2f, z0 = 0, z1 = 0.4f;
  const Eigen::Vector3f dx(x1 - x0, 0, 0), dy(0, y1 - y0, 0), dz(0, 0, z1 - z0);
  AddGrid(m, {x0, y0, z1}, dx, dy, 6, 4);  // top
  AddGrid(m, {x0, y0, z0}, dy, dx, 4, 6);  // bottom (faces down)
  AddGrid(m, {x1, y0, z0}, dy, dz, 4, 4);  // +x
  AddGrid(m, {x0, y0, z0}, dz, dy, 4, 4);  // -x
  AddGrid(m, {x0, y1, z0}, dz, dx, 4, 6);  // +y
  AddGrid(m, {x0, y0, z0}, dx, dz, 6, 4);  // -y
  for (const auto& v : m.vertices) m.colors.push_back(ToRgb(ProceduralColor(v)));
  m.ComputeVertexNormals();
  return m;
}

// OpenCV-axes camera pose at `eye` looking at `target`, world +z up.
inline Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() << x, y, z;
  pose.translation() = eye;
  return pose;
}

inline PinholeCamera TestCamera() { return {550, 550, 319.5, 239.5, 640, 480}; }

// Exact picture of `mesh` coloured by ProceduralColor (point-sampled at pixel centres,
// z-buffered); `depth` receives z along the optical axis (0 where nothing was hit).
inline cv::Mat RenderProcedural(const TriangleMesh& mesh, const PinholeCamera& cam, const Eigen::Isometry3d& pose,
                                cv::Mat* depth) {
  cv::Mat img(cam.height, cam.width, CV_8UC3, cv::Scalar(40, 40, 40));
  cv::Mat z(cam.height, cam.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  const Eigen::Isometry3d cw = pose.inverse();
  for (const auto& t : mesh.triangles) {
    Eigen::Vector3d q[3];
    Eigen::Vector2d p[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      q[k] = cw * mesh.vertices[t[k]].cast<double>();
      ok &= q[k].z() > 0.01;
      p[k] = cam.Project(q[k]);
    }
    if (!ok) continue;
    const double area = (p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[1] - p[0]).y() * (p[2] - p[0]).x();
    if (std::abs(area) < 1e-12) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].x(), p[1].x(), p[2].x()}))));
    const int x1 = std::min(cam.width - 1, static_cast<int>(std::ceil(std::max({p[0].x(), p[1].x(), p[2].x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0].y(), p[1].y(), p[2].y()}))));
    const int y1 = std::min(cam.height - 1, static_cast<int>(std::ceil(std::max({p[0].y(), p[1].y(), p[2].y()}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2d s(x, y);
        auto edge = [&](int i, int j) { return ((p[j] - s).x() * (p[i] - s).y() - (p[j] - s).y() * (p[i] - s).x()); };
        const double w0 = edge(2, 1) / area, w1 = edge(0, 2) / area, w2 = 1 - w0 - w1;
        if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9) continue;
        const double iz = w0 / q[0].z() + w1 / q[1].z() + w2 / q[2].z();
        const double zz = 1 / iz;
        if (zz >= z.at<float>(y, x)) continue;
        z.at<float>(y, x) = static_cast<float>(zz);
        const Eigen::Vector3d world = pose * (zz * (w0 / q[0].z() * q[0] + w1 / q[1].z() * q[1] + w2 / q[2].z() * q[2]));
        const Rgb c = ToRgb(ProceduralColor(world.cast<float>()));
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(c.b, c.g, c.r);
      }
    }
  }
  if (depth) {
    z.setTo(0, z == std::numeric_limits<float>::infinity());
    *depth = z;
  }
  return img;
}

// Three views around the box (2 m away, 35 degrees up), with depth when asked.
inline std::vector<TextureView> BoxViews(const TriangleMesh& mesh, bool with_depth, const std::vector<double>& azimuths = {20, 140, 260}) {
  std::vector<TextureView> views;
  for (double az : azimuths) {
    const double a = az * M_PI / 180, el = 35 * M_PI / 180, r = 2.0;
    TextureView v;
    v.camera = TestCamera();
    v.world_from_camera = LookAt({r * std::cos(el) * std::cos(a), r * std::cos(el) * std::sin(a), r * std::sin(el)}, {0, 0, 0.1});
    cv::Mat depth;
    v.color = RenderProcedural(mesh, v.camera, v.world_from_camera, &depth);
    if (with_depth) v.depth = depth;
    views.push_back(std::move(v));
  }
  return views;
}

}  // namespace vitrine::cloud::test
