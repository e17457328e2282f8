#include "vitrine/twin/office_render.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <map>

#include "vitrine/core/error.h"
#include "vitrine/synth/render.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"

namespace vitrine::twin {
namespace {

using Eigen::Vector3d;
using synth::Material;
using synth::Pattern;
using synth::Primitive;
using synth::Shape;

Eigen::Matrix3d YawDeg(double deg) { return Eigen::AngleAxisd(deg * M_PI / 180.0, Vector3d::UnitZ()).toRotationMatrix(); }

struct SceneWriter {
  synth::Scene& scene;
  int Mat(Pattern p, const Vector3d& a, const Vector3d& b, double scale, std::uint64_t seed) {
    return scene.AddMaterial(Material{p, a, b, scale, 1.0, seed});
  }
  // Box with centre `c` (local frame `r` about it) and half extents `h`.
  void Box(const Eigen::Matrix3d& r, const Vector3d& c, const Vector3d& h, int mat, int id) {
    Primitive p;
    p.shape = Shape::kBox;
    p.rotation = r;
    p.position = c;
    p.size = h;
    p.material = mat;
    p.object_id = id;
    p.texture_offset = Vector3d(id * 7.1, id * 3.3, 0);
    scene.Add(p);
  }
  void Cylinder(const Vector3d& base, double r_bottom, double r_top, double height, int mat, int id) {
    Primitive p;
    p.shape = Shape::kFrustum;
    p.position = base + Vector3d(0, 0, height / 2);
    p.size = {r_bottom, r_top, height / 2};
    p.material = mat;
    p.object_id = id;
    scene.Add(p);
  }
};

}  // namespace

void OfficeCameraOptions::Check() const {
  ProblemList p("office camera options");
  p.Require(width >= 64 && height >= 48 && width <= 8192 && height <= 8192,
            fmt::format("--width x --height must be in 64x48 .. 8192x8192, got {}x{}", width, height));
  p.Require(static_cast<std::int64_t>(width) * height <= synth::kMaxSynthPixels,
            fmt::format("--width x --height must be at most {} Mpixel, got {}x{}", synth::kMaxSynthPixels >> 20, width, height));
  p.Require(std::isfinite(focal) && focal >= 0, "focal must be >= 0");
  p.Require(supersample >= 1 && supersample <= 8, fmt::format("--supersample must be in 1..8, got {}", supersample));
  p.Require(noise_sigma >= 0 && min_visible_pixels >= 1, "noise >= 0, min visible pixels >= 1");
  p.ThrowIfAny();
}

OfficeRenderer::OfficeRenderer(const Eigen::Vector2d& room_size, const OfficeCameraOptions& options)
    : room_(room_size), options_(options) {
  options_.Check();
  const double f = options_.focal > 0 ? options_.focal : 0.55 * options_.width;
  floor_camera_.camera = {f, f, (options_.width - 1) / 2.0, (options_.height - 1) / 2.0, options_.width, options_.height};
  const Vector3d eye(room_.x() / 2, -1.0, 3.2), target(room_.x() / 2, 0.45 * room_.y(), 0.0);
  floor_camera_.plane_from_camera = synth::LookAt(eye, target);
}

OfficeFrame OfficeRenderer::Render(const std::vector<WorldItem>& items, std::uint64_t noise_seed) const {
  synth::Scene scene;
  SceneWriter w{scene};
  const double sx = room_.x(), sy = room_.y(), sz = 2.9;
  // Floor and three walls; the -Y side is open towards the camera.
  const int floor = w.Mat(Pattern::kChecker, {0.55, 0.55, 0.58}, {0.3, 0.32, 0.36}, 2.0, 11);
  const int wall = w.Mat(Pattern::kNoise, {0.85, 0.84, 0.8}, {0.7, 0.7, 0.66}, 4.0, 12);
  const int wall2 = w.Mat(Pattern::kNoise, {0.75, 0.8, 0.85}, {0.6, 0.64, 0.7}, 4.0, 13);
  w.Box(Eigen::Matrix3d::Identity(), {sx / 2, sy / 2 - 1.5, -0.01}, {sx / 2 + 3, sy / 2 + 3, 0.01}, floor, synth::kRoomObjectId);
  w.Box(Eigen::Matrix3d::Identity(), {sx / 2, sy + 0.01, sz / 2}, {sx / 2 + 3, 0.01, sz / 2}, wall2, synth::kRoomObjectId);
  w.Box(Eigen::Matrix3d::Identity(), {-0.01, sy / 2, sz / 2}, {0.01, sy / 2, sz / 2}, wall, synth::kRoomObjectId);
  w.Box(Eigen::Matrix3d::Identity(), {sx + 0.01, sy / 2, sz / 2}, {0.01, sy / 2, sz / 2}, wall, synth::kRoomObjectId);

  const int wood = w.Mat(Pattern::kWood, {0.55, 0.36, 0.2}, {0.3, 0.2, 0.11}, 3.0, 21);
  const int metal = w.Mat(Pattern::kNoise, {0.35, 0.35, 0.35}, {0.25, 0.25, 0.25}, 12, 22);
  const int keys = w.Mat(Pattern::kChecker, {0.12, 0.12, 0.13}, {0.3, 0.3, 0.32}, 60, 23);
  const int shell = w.Mat(Pattern::kUniform, {0.7, 0.7, 0.72}, {0.6, 0.6, 0.62}, 5, 24);
  const int screen = w.Mat(Pattern::kPainting, {0.2, 0.3, 0.5}, {0.7, 0.75, 0.8}, 6, 25);
  const int cloth = w.Mat(Pattern::kNoise, {0.2, 0.25, 0.5}, {0.12, 0.15, 0.3}, 20, 26);
  for (const WorldItem& it : items) {
    const Vector3d c(it.position.x(), it.position.y(), 0);
    const double yaw = std::isnan(it.yaw_deg) ? 0.0 : it.yaw_deg;
    const Eigen::Matrix3d r = YawDeg(yaw);
    if (it.object_class == "dining table") {
      w.Box(r, c + Vector3d(0, 0, 0.74), {0.7, 0.4, 0.02}, wood, it.id);
      for (double lx : {-0.62, 0.62}) {
        for (double ly : {-0.32, 0.32}) w.Box(r, c + r * Vector3d(lx, ly, 0.36), {0.03, 0.03, 0.36}, metal, it.id);
      }
    } else if (it.object_class == "keyboard") {
      w.Box(r, c + Vector3d(0, 0, 0.772), {0.22, 0.075, 0.012}, keys, it.id);
    } else if (it.object_class == "laptop") {
      // Closed lid: the yaw estimator models a laptop as its slab (an open lid's outline,
      // seen from the front, is deeper than wide and flips the long-side rule).
      w.Box(r, c + Vector3d(0, 0, 0.771), {0.165, 0.115, 0.011}, shell, it.id);
      w.Box(r, c + Vector3d(0, 0, 0.7825), {0.14, 0.09, 0.0005}, screen, it.id);  // lid logo panel
    } else if (it.object_class == "chair") {
      w.Cylinder(c, 0.28, 0.04, 0.08, metal, it.id);
      w.Cylinder(c + Vector3d(0, 0, 0.08), 0.03, 0.03, 0.36, metal, it.id);
      w.Box(Eigen::Matrix3d::Identity(), c + Vector3d(0, 0, 0.47), {0.24, 0.24, 0.04}, cloth, it.id);
      w.Box(Eigen::Matrix3d::Identity(), c + Vector3d(0, -0.24, 0.8), {0.22, 0.03, 0.28}, cloth, it.id);
    } else if (it.object_class == "person") {
      synth::AddPerson(scene, c, Vector3d(it.heading.x(), it.heading.y(), 0), it.gait_phase, it.id);
    } else {
      throw InputError("office world", "no geometry for class '" + it.object_class + "'");
    }
  }
  synth::PointLight key;
  key.position = {sx / 2, sy / 2, 2.8};
  key.intensity = Vector3d(1.0, 0.96, 0.9) * 0.9;
  key.falloff = 3.5;
  scene.lights.push_back(key);
  synth::PointLight fill = key;
  fill.position = {sx / 2, -1.5, 3.0};
  fill.intensity *= 0.5;
  fill.shadows = false;
  scene.lights.push_back(fill);
  scene.ambient = Vector3d::Constant(0.25);
  scene.room = Eigen::AlignedBox3d(Vector3d(0, 0, 0), Vector3d(sx, sy, sz));

  synth::RenderOptions ro;
  ro.supersample = options_.supersample;
  ro.threads = options_.threads;
  ro.noise_sigma = options_.noise_sigma;
  ro.noise_seed = noise_seed;
  synth::RenderedView view = synth::RenderView(scene, floor_camera_.camera, floor_camera_.plane_from_camera, ro);

  // Boxes from the object-id map.
  struct Extent {
    int x0 = INT32_MAX, y0 = INT32_MAX, x1 = -1, y1 = -1, n = 0;
  };
  std::map<int, Extent> extents;
  for (int y = 0; y < view.object_id.rows; ++y) {
    const int* row = view.object_id.ptr<int>(y);
    for (int x = 0; x < view.object_id.cols; ++x) {
      if (row[x] <= synth::kRoomObjectId) continue;
      Extent& e = extents[row[x]];
      e.x0 = std::min(e.x0, x);
      e.y0 = std::min(e.y0, y);
      e.x1 = std::max(e.x1, x);
      e.y1 = std::max(e.y1, y);
      e.n++;
    }
  }
  OfficeFrame frame;
  frame.image = view.color;
  for (const WorldItem& it : items) {
    const auto e = extents.find(it.id);
    if (e == extents.end() || e->second.n < options_.min_visible_pixels) continue;
    const Extent& x = e->second;
    frame.boxes.push_back({it.id, it.object_class, cv::Rect2f(x.x0, x.y0, x.x1 - x.x0 + 1, x.y1 - x.y0 + 1), x.n});
  }
  return frame;
}

}  // namespace vitrine::twin
