#include "vitrine/pose/yaw_synthetic.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>

#include "vitrine/core/error.h"

namespace vitrine::pose {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// An oriented box in the table frame: centre (x, y) on the table, bottom at z0.
struct Box3 {
  Eigen::Vector3d centre;  // of the bottom face
  double yaw = 0;          // rad, long axis (size.x) direction
  double pitch = 0;        // rad, tilt about the long axis (screens lean back)
  Eigen::Vector3d size;    // along axis, across, up
  cv::Scalar colour;
  int texture = 0;         // 0 plain, 1 keys on top, 2 screen on front
};

struct Face {
  std::vector<Eigen::Vector3d> corners;
  Eigen::Vector3d normal;
  cv::Scalar colour;
  int texture = 0;
  int role = 0;  // 0 side, 1 top, 2 front
};

std::vector<Face> BoxFaces(const Box3& b) {
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(b.yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(b.pitch, Eigen::Vector3d::UnitX())).toRotationMatrix();
  auto corner = [&](int i, int j, int k) {
    const Eigen::Vector3d local((i - 0.5) * b.size.x(), (j - 0.5) * b.size.y(), k * b.size.z());
    return Eigen::Vector3d(b.centre + r * local);
  };
  std::vector<Face> f;
  auto add = [&](Eigen::Vector3d a, Eigen::Vector3d bb, Eigen::Vector3d c, Eigen::Vector3d d, Eigen::Vector3d n, int role) {
    f.push_back({{a, bb, c, d}, r * n, b.colour, b.texture, role});
  };
  add(corner(0, 0, 1), corner(1, 0, 1), corner(1, 1, 1), corner(0, 1, 1), Eigen::Vector3d::UnitZ(), 1);
  add(corner(0, 0, 0), corner(1, 0, 0), corner(1, 0, 1), corner(0, 0, 1), -Eigen::Vector3d::UnitY(), 2);  // front: faces -y local
  add(corner(0, 1, 0), corner(1, 1, 0), corner(1, 1, 1), corner(0, 1, 1), Eigen::Vector3d::UnitY(), 0);
  add(corner(0, 0, 0), corner(0, 1, 0), corner(0, 1, 1), corner(0, 0, 1), -Eigen::Vector3d::UnitX(), 0);
  add(corner(1, 0, 0), corner(1, 1, 0), corner(1, 1, 1), corner(1, 0, 1), Eigen::Vector3d::UnitX(), 0);
  return f;
}

// Bilinear point on a face quad (s, t in [0, 1]).
Eigen::Vector3d OnFace(const Face& f, double s, double t) {
  return (1 - t) * ((1 - s) * f.corners[0] + s * f.corners[1]) + t * ((1 - s) * f.corners[3] + s * f.corners[2]);
}

}  // namespace

void YawSceneOptions::Check() const {
  ProblemList p("yaw scene options");
  p.Require(width >= 64 && height >= 64 && fx > 0 && fy > 0, "image must be at least 64x64 with positive focal lengths");
  p.Require(min_elevation_deg >= 10 && max_elevation_deg <= 89 && min_elevation_deg <= max_elevation_deg, "elevation range must lie in [10, 89] degrees");
  p.Require(max_relative_yaw_deg >= 0 && max_relative_yaw_deg < 90, "max relative yaw must be in [0, 90)");
  p.Require(max_clutter >= 0 && max_clutter <= 1000, fmt::format("--clutter must be in [0, 1000], got {}", max_clutter));
  p.Require(std::isfinite(noise_sigma) && noise_sigma >= 0, "--noise must be >= 0");
  p.Require(box_jitter >= 0 && box_jitter < 0.3, "--box-jitter must be in [0, 0.3)");
  p.Require(!classes.empty(), "--classes needs at least one class");
  for (const auto& c : classes) p.Require(c == "keyboard" || c == "laptop" || c == "monitor", "--classes: unknown class '" + c + "' (keyboard, laptop, monitor)");
  p.ThrowIfAny();
}

YawScene RenderYawScene(const YawSceneOptions& o, int index) {
  o.Check();
  std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + static_cast<unsigned>(index) * 7919ull + 1);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  YawScene scene;
  scene.object_class = o.classes[std::uniform_int_distribution<std::size_t>(0, o.classes.size() - 1)(rng)];

  // Object and its parts (table frame: Z up, table at Z = 0).
  std::vector<Box3> parts;
  const Eigen::Vector3d centre(uni(-0.05, 0.05), uni(-0.05, 0.05), 0);
  double distance = 0.8;
  if (scene.object_class == "keyboard") {
    const double shade = uni(0, 1) < 0.7 ? uni(25, 70) : uni(190, 235);
    parts.push_back({centre, 0, 0, {uni(0.40, 0.47), uni(0.13, 0.17), uni(0.022, 0.032)}, cv::Scalar::all(shade), 1});
    distance = uni(0.65, 1.0);
  } else if (scene.object_class == "laptop") {
    const double shade = uni(0, 1) < 0.6 ? uni(150, 205) : uni(35, 70);
    parts.push_back({centre, 0, 0, {uni(0.30, 0.36), uni(0.21, 0.25), uni(0.016, 0.024)}, cv::Scalar(shade, shade, shade + uni(-8, 8)), 0});
    distance = uni(0.7, 1.0);
  } else {
    const double shade = uni(20, 60);
    const double w = uni(0.48, 0.62), h = uni(0.28, 0.36), lift = uni(0.07, 0.12);
    parts.push_back({centre, 0, 0, {uni(0.20, 0.26), uni(0.15, 0.19), 0.015}, cv::Scalar::all(shade), 0});
    parts.push_back({centre + Eigen::Vector3d(0, 0.02, 0), 0, 0, {0.05, 0.03, lift + 0.02}, cv::Scalar::all(shade), 0});
    parts.push_back({centre + Eigen::Vector3d(0, -0.005, lift), 0, uni(-0.12, 0.0), {w, uni(0.02, 0.04), h}, cv::Scalar::all(shade), 2});
    distance = uni(1.1, 1.6);
  }

  // Camera: at `distance` from the object, `elevation` above the table, random azimuth, looking near the object.
  const double azimuth = uni(-180, 180) * kDeg, elevation = uni(o.min_elevation_deg, o.max_elevation_deg) * kDeg;
  const Eigen::Vector3d target = centre + Eigen::Vector3d(uni(-0.08, 0.08), uni(-0.08, 0.08), scene.object_class == "monitor" ? 0.15 : 0.0);
  const Eigen::Vector3d cam_pos = target + distance * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
  const Eigen::Vector3d z = (target - cam_pos).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d rot;
  rot << x, y, z;
  const double roll = uni(-3, 3) * kDeg;
  rot = rot * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  scene.geometry.camera = {o.fx, o.fy, o.width / 2.0 + uni(-5, 5), o.height / 2.0 + uni(-5, 5), o.width, o.height};
  scene.geometry.plane_from_camera.linear() = rot;
  scene.geometry.plane_from_camera.translation() = cam_pos;

  // Yaw: facing the camera (axis along the camera's right) plus a random turn.
  const Eigen::Vector3d right = rot.col(0);
  const double facing = std::atan2(right.y(), right.x());
  const double yaw = facing + uni(-o.max_relative_yaw_deg, o.max_relative_yaw_deg) * kDeg;
  scene.yaw_deg = std::remainder(yaw / kDeg, 360.0);
  if (scene.yaw_deg <= -180) scene.yaw_deg += 360;
  const Eigen::Matrix3d yaw_r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (auto& p : parts) {
    p.centre = centre + yaw_r * (p.centre - centre);
    p.yaw = yaw;
  }

  const Eigen::Isometry3d camera_from_plane = scene.geometry.plane_from_camera.inverse();
  auto project = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d c = camera_from_plane * p;
    const Eigen::Vector2d px = scene.geometry.camera.Project(c);
    return cv::Point2d(px.x(), px.y());
  };
  auto to_fixed = [](const std::vector<cv::Point2d>& pts) {  // 4 fractional bits for anti-aliased drawing
    std::vector<cv::Point> out;
    for (const auto& p : pts) out.emplace_back(static_cast<int>(std::lround(p.x * 16)), static_cast<int>(std::lround(p.y * 16)));
    return out;
  };

  // Table: textured plane warped into the image; wall behind it.
  const double table_half = 1.2, tex_res = 0.002;
  const int tex_n = static_cast<int>(2 * table_half / tex_res);
  const double base_shade = uni(0, 1);
  cv::Scalar table_colour = base_shade < 0.35 ? cv::Scalar(uni(120, 150), uni(165, 195), uni(200, 230))   // light wood
                            : base_shade < 0.6 ? cv::Scalar::all(uni(200, 240))                             // white
                            : base_shade < 0.8 ? cv::Scalar::all(uni(110, 150))                             // grey
                                               : cv::Scalar(uni(40, 70), uni(70, 100), uni(100, 140));      // dark wood
  cv::Mat tex(tex_n, tex_n, CV_32FC3);
  {
    cv::Mat grain(tex_n, 1, CV_32F), noise(tex_n, tex_n, CV_32F);
    const double f1 = uni(20, 60), f2 = uni(80, 200), amp = base_shade < 0.35 || base_shade >= 0.8 ? 0.08 : 0.02;
    for (int i = 0; i < tex_n; ++i) grain.at<float>(i) = static_cast<float>(1 + amp * std::sin(i * tex_res * f1 + 0.5 * std::sin(i * tex_res * f2)));
    cv::RNG cvrng(static_cast<uint64_t>(rng()));
    cvrng.fill(noise, cv::RNG::NORMAL, 0, 0.03);
    cv::GaussianBlur(noise, noise, cv::Size(), 2.0);
    for (int yy = 0; yy < tex_n; ++yy) {
      auto* row = tex.ptr<cv::Vec3f>(yy);
      for (int xx = 0; xx < tex_n; ++xx) {
        const float g = grain.at<float>(xx) + noise.at<float>(yy, xx);
        row[xx] = cv::Vec3f(static_cast<float>(table_colour[0] * g), static_cast<float>(table_colour[1] * g), static_cast<float>(table_colour[2] * g));
      }
    }
  }
  // Texture pixel (i, j) = plane point (-half + i res, half - j res).
  Eigen::Matrix3d plane_from_tex;
  plane_from_tex << tex_res, 0, -table_half, 0, -tex_res, table_half, 0, 0, 1;
  const Eigen::Matrix3d img_from_tex = scene.geometry.ImageFromPlane(0) * plane_from_tex;
  cv::Matx33d h;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) h(r, c) = img_from_tex(r, c);
  cv::Mat canvas(o.height, o.width, CV_32FC3, cv::Scalar(uni(140, 220), uni(140, 220), uni(140, 220)));  // wall / floor far away
  cv::warpPerspective(tex, canvas, cv::Mat(h), canvas.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
  canvas.convertTo(canvas, CV_8UC3);

  // Light: direction for face shading and the shadow offset.
  const double light_az = uni(-180, 180) * kDeg, light_el = uni(35, 80) * kDeg;
  const Eigen::Vector3d light(std::cos(light_el) * std::cos(light_az), std::cos(light_el) * std::sin(light_az), std::sin(light_el));

  // Clutter on the table, kept clear of the object's footprint.
  const double clear_radius = 0.5 * std::max(parts[0].size.x(), parts.back().size.x()) + 0.06;
  const int n_clutter = std::uniform_int_distribution<int>(0, o.max_clutter)(rng);
  for (int k = 0; k < n_clutter; ++k) {
    Eigen::Vector3d p;
    do {
      p = centre + Eigen::Vector3d(uni(-0.6, 0.6), uni(-0.6, 0.6), 0);
    } while ((p - centre).norm() < clear_radius + 0.05);
    const int kind = std::uniform_int_distribution<int>(0, 2)(rng);
    const double a = uni(0, std::numbers::pi);
    const Eigen::Vector3d u(std::cos(a), std::sin(a), 0), v(-std::sin(a), std::cos(a), 0);
    std::vector<cv::Point2d> poly;
    cv::Scalar colour;
    if (kind == 0) {  // paper
      const double w = uni(0.1, 0.21), l = uni(0.15, 0.3);
      for (auto [s, t] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) poly.push_back(project(p + 0.5 * w * s * u + 0.5 * l * t * v));
      colour = cv::Scalar::all(uni(215, 250));
    } else if (kind == 1) {  // mug / round thing: top rim as a polygon
      const double rad = uni(0.03, 0.05);
      for (int i = 0; i < 24; ++i) poly.push_back(project(p + rad * (std::cos(i * std::numbers::pi / 12) * u + std::sin(i * std::numbers::pi / 12) * v) + Eigen::Vector3d(0, 0, uni(0.0, 0.002))));
      colour = cv::Scalar(uni(20, 230), uni(20, 230), uni(20, 230));
    } else {  // pen
      const double l = uni(0.1, 0.16), w = 0.008;
      for (auto [s, t] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) poly.push_back(project(p + 0.5 * w * s * u + 0.5 * l * t * v));
      colour = cv::Scalar(uni(0, 200), uni(0, 200), uni(0, 200));
    }
    cv::fillConvexPoly(canvas, to_fixed(poly), colour, cv::LINE_AA, 4);
  }

  // Soft shadow: the object's outline cast along the light onto the table.
  {
    cv::Mat shadow = cv::Mat::zeros(canvas.size(), CV_32F);
    for (const auto& part : parts) {
      for (const auto& f : BoxFaces(part)) {
        std::vector<cv::Point2d> poly;
        for (const auto& c : f.corners) {
          const Eigen::Vector3d on_table = c - light * (c.z() / light.z());
          poly.push_back(project(on_table));
        }
        cv::fillConvexPoly(shadow, to_fixed(poly), cv::Scalar(1.0), cv::LINE_AA, 4);
      }
    }
    cv::GaussianBlur(shadow, shadow, cv::Size(), uni(2, 6));
    const double strength = uni(0.15, 0.45);
    cv::Mat f;
    canvas.convertTo(f, CV_32FC3);
    std::vector<cv::Mat> ch;
    cv::split(f, ch);
    for (auto& c : ch) c = c.mul(1.0 - strength * shadow);
    cv::merge(ch, f);
    f.convertTo(canvas, CV_8UC3);
  }

  // Object faces: back-face culling, then far-to-near (painter's algorithm).
  std::vector<Face> faces;
  for (const auto& part : parts)
    for (auto& f : BoxFaces(part)) faces.push_back(f);
  std::vector<std::pair<double, int>> order;
  for (int i = 0; i < static_cast<int>(faces.size()); ++i) {
    Eigen::Vector3d mid = Eigen::Vector3d::Zero();
    for (const auto& c : faces[i].corners) mid += c / 4.0;
    if (faces[i].normal.dot(cam_pos - mid) <= 0) continue;
    order.emplace_back(-(mid - cam_pos).norm(), i);
  }
  std::sort(order.begin(), order.end());
  const double ambient = uni(0.35, 0.6);
  std::vector<cv::Point2d> outline;
  for (const auto& [neg_d, i] : order) {
    const Face& f = faces[i];
    const double shade = ambient + (1 - ambient) * std::max(0.0, f.normal.dot(light));
    std::vector<cv::Point2d> poly;
    for (const auto& c : f.corners) poly.push_back(project(c));
    outline.insert(outline.end(), poly.begin(), poly.end());
    cv::fillConvexPoly(canvas, to_fixed(poly), f.colour * shade, cv::LINE_AA, 4);
    if (f.texture == 1 && f.role == 1) {  // keys: a grid of slightly lighter caps on the top face
      const int cols = 18, rows = 6;
      for (int r = 0; r < rows; ++r) {
        for (int c = 0; c < cols; ++c) {
          const double s0 = 0.03 + 0.94 * c / cols, t0 = 0.06 + 0.88 * r / rows;
          const double s1 = s0 + 0.94 / cols * 0.8, t1 = t0 + 0.88 / rows * 0.75;
          const std::vector<cv::Point2d> key = {project(OnFace(f, s0, t0)), project(OnFace(f, s1, t0)), project(OnFace(f, s1, t1)), project(OnFace(f, s0, t1))};
          cv::fillConvexPoly(canvas, to_fixed(key), f.colour * shade * 1.35 + cv::Scalar::all(12), cv::LINE_AA, 4);
        }
      }
    } else if (f.texture == 2 && f.role == 2) {  // screen: a lit panel inside the bezel
      const std::vector<cv::Point2d> scr = {project(OnFace(f, 0.03, 0.05)), project(OnFace(f, 0.97, 0.05)), project(OnFace(f, 0.97, 0.95)), project(OnFace(f, 0.03, 0.95))};
      cv::fillConvexPoly(canvas, to_fixed(scr), cv::Scalar(uni(60, 200), uni(60, 200), uni(60, 200)), cv::LINE_AA, 4);
    }
  }
  std::vector<cv::Point2f> outline_f(outline.begin(), outline.end());
  scene.true_box = cv::boundingRect(outline_f);
  {
    const auto& b = scene.true_box;
    std::normal_distribution<double> jitter(0, o.box_jitter);
    const double x0 = b.x + jitter(rng) * b.width, x1 = b.x + b.width + jitter(rng) * b.width;
    const double y0 = b.y + jitter(rng) * b.height, y1 = b.y + b.height + jitter(rng) * b.height;
    scene.box = cv::Rect2d(cv::Point2d(std::min(x0, x1), std::min(y0, y1)), cv::Point2d(std::max(x0, x1), std::max(y0, y1)));
  }

  // Lighting gradient, vignetting, blur and sensor noise.
  cv::Mat f;
  canvas.convertTo(f, CV_32FC3, 1.0 / 255);
  const double gx = uni(-0.3, 0.3), gy = uni(-0.3, 0.3), gain = uni(0.75, 1.2);
  for (int yy = 0; yy < f.rows; ++yy) {
    auto* row = f.ptr<cv::Vec3f>(yy);
    for (int xx = 0; xx < f.cols; ++xx) {
      const double nx = (xx - f.cols / 2.0) / f.cols, ny = (yy - f.rows / 2.0) / f.rows;
      const float g = static_cast<float>(gain * (1 + gx * nx + gy * ny) * (1 - 0.35 * (nx * nx + ny * ny)));
      row[xx] *= g;
    }
  }
  cv::GaussianBlur(f, f, cv::Size(), 0.7);
  cv::Mat noise(f.size(), CV_32FC3);
  cv::RNG cvrng(static_cast<uint64_t>(rng()));
  cvrng.fill(noise, cv::RNG::NORMAL, 0, o.noise_sigma / 255.0);
  f += noise;
  f.convertTo(scene.image, CV_8UC3, 255);
  return scene;
}

}  // namespace vitrine::pose
