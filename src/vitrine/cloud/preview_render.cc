#include "vitrine/cloud/preview_render.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

cv::Vec3b ToBgr(const Eigen::Vector3f& rgb) {
  auto c = [](float v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v * 255.0f), 0L, 255L)); };
  return {c(rgb.z()), c(rgb.y()), c(rgb.x())};
}

Eigen::Vector3f ColorOf(const std::vector<Rgb>& colors, std::size_t i, const PreviewOptions& o) {
  if (colors.empty()) return o.uniform_color;
  return Eigen::Vector3f(colors[i].r, colors[i].g, colors[i].b) / 255.0f;
}

// Head-light: ambient + diffuse from the viewing direction, two-sided.
float Shading(const Eigen::Vector3f& normal_cam, const Eigen::Vector3f& ray_cam) {
  const float d = std::abs(normal_cam.normalized().dot(ray_cam.normalized()));
  return 0.35f + 0.65f * d;
}

cv::Mat Background(const PinholeCamera& c, const PreviewOptions& o) {
  return cv::Mat(c.height, c.width, CV_8UC3, o.background);
}

}  // namespace

void PreviewOptions::Check() const {
  ProblemList p("preview options");
  p.Require(point_radius >= 0 && point_radius <= 20, "point radius in 0..20 px");
  p.ThrowIfAny();
}

Eigen::Isometry3d OrbitView(const Bounds& bounds, const PinholeCamera& camera, double azimuth_deg, double elevation_deg, const Eigen::Vector3d& up_in) {
  if (bounds.empty()) throw InputError("preview", "nothing to look at (empty bounds)");
  camera.Check("preview camera");
  const Eigen::Vector3d centre = (0.5f * (bounds.min + bounds.max)).cast<double>();
  const double radius = std::max(1e-6, 0.5 * static_cast<double>((bounds.max - bounds.min).norm()));
  const Eigen::Vector3d up = up_in.normalized();
  // A horizontal basis perpendicular to `up`.
  Eigen::Vector3d ex = std::abs(up.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  ex = (ex - ex.dot(up) * up).normalized();
  const Eigen::Vector3d ey = up.cross(ex);
  const double az = azimuth_deg * M_PI / 180, el = elevation_deg * M_PI / 180;
  const Eigen::Vector3d dir = std::cos(el) * (std::cos(az) * ex + std::sin(az) * ey) + std::sin(el) * up;  // centre -> eye
  const double half_fov = std::atan(0.5 * std::min(camera.width / camera.fx, camera.height / camera.fy));
  const double distance = radius / std::sin(std::max(1e-3, half_fov)) * 1.05;
  const Eigen::Vector3d eye = centre + distance * dir;
  const Eigen::Vector3d z = (centre - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) x = z.cross(ex);  // looking straight along up
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = y;
  t.linear().col(2) = z;
  t.translation() = eye;
  return t;
}

cv::Mat RenderPoints(const PointCloud& cloud, const PinholeCamera& c, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& o) {
  o.Check();
  c.Check("preview camera");
  if (cloud.empty()) throw InputError("point cloud", "empty: nothing to render");
  cloud.Check();
  const Eigen::Isometry3f cw = world_from_camera.inverse().cast<float>();
  cv::Mat img = Background(c, o);
  cv::Mat depth(c.height, c.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  const int r = o.point_radius;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f p = cw * cloud.points[i];
    if (p.z() <= 1e-6f) continue;
    const float u = static_cast<float>(c.fx) * p.x() / p.z() + static_cast<float>(c.cx);
    const float v = static_cast<float>(c.fy) * p.y() / p.z() + static_cast<float>(c.cy);
    const int ui = static_cast<int>(std::lround(u)), vi = static_cast<int>(std::lround(v));
    if (ui < -r || vi < -r || ui >= c.width + r || vi >= c.height + r) continue;
    Eigen::Vector3f col = ColorOf(cloud.colors, i, o);
    if (o.shade && cloud.HasNormals()) col *= Shading(cw.linear() * cloud.normals[i], p);
    const cv::Vec3b bgr = ToBgr(col);
    for (int y = std::max(0, vi - r); y <= std::min(c.height - 1, vi + r); ++y) {
      float* drow = depth.ptr<float>(y);
      cv::Vec3b* irow = img.ptr<cv::Vec3b>(y);
      for (int x = std::max(0, ui - r); x <= std::min(c.width - 1, ui + r); ++x) {
        if (p.z() < drow[x]) {
          drow[x] = p.z();
          irow[x] = bgr;
        }
      }
    }
  }
  return img;
}

namespace {

// Rasterises the triangles with a z-buffer; `color(t, w)` gives the RGB (0..1) of triangle t
// at perspective-correct barycentric weights w.
template <typename ColorFn>
cv::Mat Rasterise(const TriangleMesh& mesh, const PinholeCamera& c, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& o,
                  cv::Mat* depth_out, ColorFn&& color) {
  const Eigen::Isometry3f cw = world_from_camera.inverse().cast<float>();
  std::vector<Eigen::Vector3f> cam(mesh.vertices.size());
  for (std::size_t i = 0; i < cam.size(); ++i) cam[i] = cw * mesh.vertices[i];
  cv::Mat img = Background(c, o);
  cv::Mat depth(c.height, c.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  const float fx = static_cast<float>(c.fx), fy = static_cast<float>(c.fy), cx = static_cast<float>(c.cx), cy = static_cast<float>(c.cy);
  for (std::size_t ti = 0; ti < mesh.triangles.size(); ++ti) {
    const auto& t = mesh.triangles[ti];
    const Eigen::Vector3f& a = cam[t[0]];
    const Eigen::Vector3f& b = cam[t[1]];
    const Eigen::Vector3f& d = cam[t[2]];
    if (a.z() <= 1e-6f || b.z() <= 1e-6f || d.z() <= 1e-6f) continue;  // no near-plane clipping: previews look from outside
    const Eigen::Vector2f pa(fx * a.x() / a.z() + cx, fy * a.y() / a.z() + cy), pb(fx * b.x() / b.z() + cx, fy * b.y() / b.z() + cy),
        pd(fx * d.x() / d.z() + cx, fy * d.y() / d.z() + cy);
    const float area = (pb.x() - pa.x()) * (pd.y() - pa.y()) - (pb.y() - pa.y()) * (pd.x() - pa.x());
    if (std::abs(area) < 1e-12f) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({pa.x(), pb.x(), pd.x()})))),
              x1 = std::min(c.width - 1, static_cast<int>(std::ceil(std::max({pa.x(), pb.x(), pd.x()})))),
              y0 = std::max(0, static_cast<int>(std::floor(std::min({pa.y(), pb.y(), pd.y()})))),
              y1 = std::min(c.height - 1, static_cast<int>(std::ceil(std::max({pa.y(), pb.y(), pd.y()}))));
    if (x0 > x1 || y0 > y1) continue;
    const Eigen::Vector3f face_n = (b - a).cross(d - a);
    const float shade = o.shade ? Shading(face_n, (a + b + d) / 3.0f) : 1.0f;
    for (int y = y0; y <= y1; ++y) {
      float* drow = depth.ptr<float>(y);
      cv::Vec3b* irow = img.ptr<cv::Vec3b>(y);
      for (int x = x0; x <= x1; ++x) {
        const float px = x, py = y;
        // Barycentric weights of the pixel centre.
        const float w0 = ((pb.x() - px) * (pd.y() - py) - (pb.y() - py) * (pd.x() - px)) / area;
        const float w1 = ((pd.x() - px) * (pa.y() - py) - (pd.y() - py) * (pa.x() - px)) / area;
        const float w2 = 1.0f - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        // Perspective-correct depth: interpolate 1/z.
        const float inv_z = w0 / a.z() + w1 / b.z() + w2 / d.z();
        const float z = 1.0f / inv_z;
        if (z >= drow[x]) continue;
        drow[x] = z;
        const Eigen::Vector3f w(w0 / a.z() * z, w1 / b.z() * z, w2 / d.z() * z);
        irow[x] = ToBgr(color(ti, w) * shade);
      }
    }
  }
  if (depth_out) *depth_out = depth;
  return img;
}

}  // namespace

cv::Mat RenderMesh(const TriangleMesh& mesh, const PinholeCamera& c, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& o,
                   cv::Mat* depth) {
  o.Check();
  c.Check("preview camera");
  if (mesh.empty()) throw InputError("mesh", "no triangles: nothing to render");
  mesh.Check();
  return Rasterise(mesh, c, world_from_camera, o, depth, [&](std::size_t ti, const Eigen::Vector3f& w) {
    const auto& t = mesh.triangles[ti];
    return Eigen::Vector3f(w.x() * ColorOf(mesh.colors, t[0], o) + w.y() * ColorOf(mesh.colors, t[1], o) +
                           w.z() * ColorOf(mesh.colors, t[2], o));
  });
}

cv::Mat RenderTexturedMesh(const TexturedMesh& tm, const PinholeCamera& c, const Eigen::Isometry3d& world_from_camera,
                           const PreviewOptions& o, cv::Mat* depth) {
  o.Check();
  c.Check("preview camera");
  tm.Check("textured mesh");
  return Rasterise(tm.mesh, c, world_from_camera, o, depth, [&](std::size_t ti, const Eigen::Vector3f& w) {
    const auto& t = tm.mesh.triangles[ti];
    const Eigen::Vector2f uv = w.x() * tm.uvs[t[0]] + w.y() * tm.uvs[t[1]] + w.z() * tm.uvs[t[2]];
    return Eigen::Vector3f(SampleTexture(tm.atlas, uv) / 255.0f);
  });
}

}  // namespace vitrine::cloud
