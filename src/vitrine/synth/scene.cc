// Scene layouts: room, gallery and office, built from primitives with a seeded generator.
#include "vitrine/synth/scene.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "vitrine/core/enum_names.h"
#include "vitrine/core/error.h"
#include "vitrine/synth/random.h"

namespace vitrine::synth {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

// Rotation whose local z axis is `axis` and whose local x axis is as close to `x_hint` as possible.
Matrix3d FrameZ(const Vector3d& axis, const Vector3d& x_hint) {
  const Vector3d z = axis.normalized();
  Vector3d x = x_hint - x_hint.dot(z) * z;
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  return r;
}

Matrix3d Yaw(double a) { return Eigen::AngleAxisd(a, Vector3d::UnitZ()).toRotationMatrix(); }

Vector3d Gray(double v) { return Vector3d::Constant(v); }

// Builds a scene; keeps the random stream and the texture mode in one place.
class Builder {
 public:
  Builder(Scene& scene, const SceneOptions& options) : s_(scene), rng_(options.seed ^ 0x5ce9e5eedULL), options_(options) {}

  Rng& rng() { return rng_; }
  int NewObject() { return next_object_++; }

  int Mat(Pattern pattern, const Vector3d& a, const Vector3d& b, double scale, double contrast = 1.0) {
    Material m;
    m.pattern = pattern;
    m.color_a = a;
    m.color_b = b;
    m.scale = scale;
    m.contrast = contrast;
    m.seed = rng_.Next();
    return s_.AddMaterial(m);
  }
  // A random tint around `base`, so repeated objects differ a little.
  Vector3d Jitter(const Vector3d& base, double amount = 0.08) {
    return (base + Vector3d(rng_.Uniform(-amount, amount), rng_.Uniform(-amount, amount), rng_.Uniform(-amount, amount)))
        .cwiseMax(0.03)
        .cwiseMin(0.95);
  }
  int Wood() {
    const Vector3d a = Jitter({0.55, 0.36, 0.2});
    return Mat(Pattern::kWood, a, a * 0.55, rng_.Uniform(2.5, 4.0));
  }
  int Marble() {
    const Vector3d a = Jitter({0.85, 0.84, 0.8}, 0.05);
    return Mat(Pattern::kMarble, a, Jitter({0.35, 0.35, 0.38}), rng_.Uniform(2.0, 4.0));
  }
  int Plaster(const Vector3d& base) { return Mat(Pattern::kNoise, Jitter(base, 0.04), Jitter(base * 0.75, 0.03), rng_.Uniform(3, 6)); }
  int Painting() {
    return Mat(Pattern::kPainting, Gray(0.5), Jitter({0.8, 0.75, 0.7}, 0.15), rng_.Uniform(2.5, 6.0));
  }
  int Fabric(const Vector3d& base) { return Mat(Pattern::kNoise, Jitter(base), Jitter(base * 0.6), rng_.Uniform(15, 25)); }

  Vector3d Offset() { return {rng_.Uniform(-50, 50), rng_.Uniform(-50, 50), rng_.Uniform(-50, 50)}; }

  void Quad(const Vector3d& center, const Vector3d& normal, const Vector3d& x_axis, double hx, double hy, int mat, int id) {
    Primitive p;
    p.shape = Shape::kQuad;
    p.rotation = FrameZ(normal, x_axis);
    p.position = center;
    p.size = {hx, hy, 0};
    p.material = mat;
    p.object_id = id;
    p.texture_offset = Offset();
    s_.Add(p);
  }
  void Box(const Vector3d& center, const Vector3d& half, double yaw, int mat, int id) {
    Primitive p;
    p.shape = Shape::kBox;
    p.rotation = Yaw(yaw);
    p.position = center;
    p.size = half;
    p.material = mat;
    p.object_id = id;
    p.texture_offset = Offset();
    s_.Add(p);
  }
  void Sphere(const Vector3d& center, double r, int mat, int id) {
    Primitive p;
    p.shape = Shape::kSphere;
    p.position = center;
    p.size = {r, r, r};
    p.material = mat;
    p.object_id = id;
    p.texture_offset = Offset();
    s_.Add(p);
  }
  // Vertical frustum standing on z = `base_z`.
  void Frustum(double x, double y, double base_z, double r_bottom, double r_top, double height, int mat, int id) {
    Primitive p;
    p.shape = Shape::kFrustum;
    p.position = {x, y, base_z + height / 2};
    p.size = {r_bottom, r_top, height / 2};
    p.material = mat;
    p.object_id = id;
    p.texture_offset = Offset();
    s_.Add(p);
  }

  // Floor, four walls and ceiling of an axis-aligned room [0, sx] x [0, sy] x [0, sz].
  void Room(double sx, double sy, double sz, int floor_mat, const int wall_mats[4], int ceiling_mat) {
    s_.room = Eigen::AlignedBox3d(Vector3d::Zero(), Vector3d(sx, sy, sz));
    // The shell is a little larger than the room so its edges close without gaps.
    const double e = 0.01;
    Quad({sx / 2, sy / 2, 0}, Vector3d::UnitZ(), Vector3d::UnitX(), sx / 2 + e, sy / 2 + e, floor_mat, kRoomObjectId);
    Quad({sx / 2, sy / 2, sz}, -Vector3d::UnitZ(), Vector3d::UnitX(), sx / 2 + e, sy / 2 + e, ceiling_mat, kRoomObjectId);
    Quad({sx / 2, 0, sz / 2}, Vector3d::UnitY(), Vector3d::UnitX(), sx / 2 + e, sz / 2 + e, wall_mats[0], kRoomObjectId);
    Quad({sx / 2, sy, sz / 2}, -Vector3d::UnitY(), Vector3d::UnitX(), sx / 2 + e, sz / 2 + e, wall_mats[1], kRoomObjectId);
    Quad({0, sy / 2, sz / 2}, Vector3d::UnitX(), Vector3d::UnitY(), sy / 2 + e, sz / 2 + e, wall_mats[2], kRoomObjectId);
    Quad({sx, sy / 2, sz / 2}, -Vector3d::UnitX(), Vector3d::UnitY(), sy / 2 + e, sz / 2 + e, wall_mats[3], kRoomObjectId);
  }

  // A framed picture on a wall: `wall_point` on the wall plane, `normal` pointing into the room.
  void Picture(const Vector3d& wall_point, const Vector3d& normal, double w, double h) {
    const Vector3d along = Vector3d::UnitZ().cross(normal).normalized();
    const int frame_id = NewObject();
    const int frame_mat = rng_.Uniform() < 0.5 ? Wood() : Mat(Pattern::kUniform, Jitter({0.15, 0.13, 0.1}), Gray(0.1), 8);
    Primitive frame;
    frame.shape = Shape::kBox;
    frame.rotation = FrameZ(Vector3d::UnitZ(), along);
    frame.position = wall_point + normal * 0.015;
    // Box axes: x along the wall, y along the normal, z up.
    frame.rotation.col(0) = along;
    frame.rotation.col(1) = normal.normalized();
    frame.rotation.col(2) = along.cross(normal.normalized());
    frame.size = {w / 2 + 0.05, 0.015, h / 2 + 0.05};
    frame.material = frame_mat;
    frame.object_id = frame_id;
    frame.texture_offset = Offset();
    s_.Add(frame);
    Quad(wall_point + normal * 0.031, normal, along, w / 2, h / 2, Painting(), frame_id);
  }

  // A pedestal (box) with a random artefact on top.
  void Pedestal(double x, double y, double half_width, double height) {
    const int id = NewObject();
    const int mat = rng_.Uniform() < 0.6 ? Marble() : Plaster({0.8, 0.78, 0.74});
    Box({x, y, height / 2}, {half_width, half_width, height / 2}, rng_.Uniform(-0.2, 0.2), mat, id);
    Artefact(x, y, height, half_width * 0.8);
  }

  void Artefact(double x, double y, double z, double size) {
    const int id = NewObject();
    const double u = rng_.Uniform();
    const int glaze = Painting();
    const int stone = rng_.Uniform() < 0.5 ? Marble() : Mat(Pattern::kNoise, Jitter({0.45, 0.32, 0.18}), Jitter({0.2, 0.15, 0.1}), 9);
    const double s = size;
    switch (static_cast<int>(u * 6)) {
      case 0:  // sphere on a small foot
        Frustum(x, y, z, 0.35 * s, 0.2 * s, 0.15 * s, stone, id);
        Sphere({x, y, z + 0.15 * s + 0.7 * s}, 0.7 * s, glaze, id);
        break;
      case 1:  // vase: foot, body, neck, lip
        Frustum(x, y, z, 0.35 * s, 0.3 * s, 0.12 * s, glaze, id);
        Sphere({x, y, z + 0.12 * s + 0.55 * s}, 0.6 * s, glaze, id);
        Frustum(x, y, z + 0.9 * s, 0.22 * s, 0.16 * s, 0.6 * s, glaze, id);
        Frustum(x, y, z + 1.5 * s, 0.16 * s, 0.3 * s, 0.18 * s, glaze, id);
        break;
      case 2:  // column with a ball
        Frustum(x, y, z, 0.3 * s, 0.25 * s, 1.2 * s, stone, id);
        Sphere({x, y, z + 1.2 * s + 0.35 * s}, 0.38 * s, glaze, id);
        break;
      case 3:  // cone
        Frustum(x, y, z, 0.75 * s, 0.03 * s, 1.4 * s, rng_.Uniform() < 0.5 ? glaze : stone, id);
        break;
      case 4: {  // stacked blocks
        double zz = z;
        double half = 0.55 * s;
        for (int i = 0; i < 3; ++i) {
          const double hz = half * rng_.Uniform(0.5, 0.9);
          Box({x, y, zz + hz}, {half, half * rng_.Uniform(0.6, 1.0), hz}, rng_.Uniform(0, M_PI), i == 1 ? glaze : stone, id);
          zz += 2 * hz;
          half *= 0.7;
        }
        break;
      }
      default:  // bust: shoulders, neck, head
        Frustum(x, y, z, 0.65 * s, 0.4 * s, 0.45 * s, stone, id);
        Frustum(x, y, z + 0.45 * s, 0.16 * s, 0.14 * s, 0.25 * s, stone, id);
        Sphere({x, y, z + 0.7 * s + 0.35 * s}, 0.38 * s, stone, id);
        break;
    }
  }

  void Light(const Vector3d& pos, double intensity, bool shadows, double falloff = 3.0) {
    PointLight l;
    l.position = pos;
    l.intensity = Vector3d(1.0, 0.96, 0.9) * intensity * options_.light_intensity;
    l.falloff = falloff;
    l.shadows = shadows;
    s_.lights.push_back(l);
  }

 private:
  Scene& s_;
  Rng rng_;
  const SceneOptions& options_;
  int next_object_ = 1;
};

void BuildGallery(Builder& b, Scene& s) {
  const double sx = 12, sy = 6, sz = 3.5;
  const int walls[4] = {b.Plaster({0.78, 0.74, 0.66}), b.Plaster({0.7, 0.74, 0.78}), b.Plaster({0.8, 0.78, 0.72}),
                        b.Plaster({0.62, 0.58, 0.55})};
  b.Room(sx, sy, sz, b.Mat(Pattern::kPlanks, b.Jitter({0.5, 0.34, 0.2}), {0.3, 0.19, 0.1}, 5.5),
         walls, b.Mat(Pattern::kNoise, Gray(0.9), Gray(0.8), 2.0));
  for (double x : {2.0, 4.6, 7.2, 9.8}) {
    b.Picture({x + b.rng().Uniform(-0.3, 0.3), 0, 1.75}, Vector3d::UnitY(), b.rng().Uniform(0.8, 1.4), b.rng().Uniform(0.6, 1.0));
    b.Picture({x + b.rng().Uniform(-0.3, 0.3), sy, 1.75}, -Vector3d::UnitY(), b.rng().Uniform(0.8, 1.4), b.rng().Uniform(0.6, 1.0));
  }
  b.Picture({sx, 2.0, 1.8}, -Vector3d::UnitX(), 1.6, 1.1);
  b.Picture({sx, 4.3, 1.7}, -Vector3d::UnitX(), 1.0, 1.3);
  for (double x : {3.2, 5.8, 8.4, 11.0}) {
    b.Pedestal(x, 0.75, 0.2, b.rng().Uniform(0.9, 1.15));
    b.Pedestal(x, 5.25, 0.2, b.rng().Uniform(0.9, 1.15));
  }
  b.Pedestal(6.0, 3.0, 0.3, 0.8);
  for (double x : {3.0, 9.3}) {
    const int id = b.NewObject();
    const int wood = b.Wood();
    b.Box({x, 3.0, 0.42}, {0.8, 0.22, 0.04}, 0, wood, id);
    b.Box({x - 0.65, 3.0, 0.19}, {0.05, 0.18, 0.19}, 0, wood, id);
    b.Box({x + 0.65, 3.0, 0.19}, {0.05, 0.18, 0.19}, 0, wood, id);
  }
  // Information kiosk close to the suggested stereo view: the near end of the depth range.
  {
    const int id = b.NewObject();
    b.Box({1.5, 2.1, 0.55}, {0.25, 0.3, 0.55}, 0.15, b.Wood(), id);
    b.Quad({1.5, 2.1, 1.101}, Vector3d::UnitZ(), Vector3d::UnitX(), 0.2, 0.24, b.Painting(), id);
  }
  b.Light({4.0, 2.5, 3.3}, 0.9, true);
  b.Light({9.0, 3.5, 3.3}, 0.7, false);
  s.ambient = Gray(0.22);
  s.stereo_view = LookAt({0.6, 2.6, 1.25}, {8.0, 3.3, 0.95});
  s.walk_path = {{1.0, 2.3, 0}, {4.5, 2.1, 0}, {8.0, 2.2, 0}, {10.8, 2.8, 0}};
  s.person_path = {{10.0, 4.6, 0}, {3.2, 4.6, 0}};
  s.orbit_center = {6.0, 3.0, 0.9};
  s.orbit_radius = 1.2;
}

void BuildOffice(Builder& b, Scene& s) {
  const double sx = 8, sy = 6, sz = 2.9;
  const int walls[4] = {b.Plaster({0.85, 0.85, 0.82}), b.Plaster({0.75, 0.8, 0.85}), b.Plaster({0.85, 0.82, 0.75}),
                        b.Plaster({0.7, 0.72, 0.7})};
  b.Room(sx, sy, sz, b.Mat(Pattern::kChecker, b.Jitter({0.55, 0.55, 0.58}), {0.3, 0.32, 0.36}, 2.0), walls,
         b.Mat(Pattern::kNoise, Gray(0.92), Gray(0.82), 3.0));
  // Whiteboard and posters.
  {
    const int id = b.NewObject();
    b.Box({sx - 0.01, 3.0, 1.5}, {0.01, 1.0, 0.6}, 0, b.Mat(Pattern::kUniform, Gray(0.6), Gray(0.5), 5), id);
    b.Quad({sx - 0.021, 3.0, 1.5}, -Vector3d::UnitX(), Vector3d::UnitY(), 0.95, 0.55,
           b.Mat(Pattern::kNoise, Gray(0.9), Gray(0.7), 8.0), id);
  }
  b.Picture({2.0, 0, 1.6}, Vector3d::UnitY(), 0.7, 0.9);
  b.Picture({5.5, 0, 1.6}, Vector3d::UnitY(), 1.0, 0.7);
  for (double dx : {2.5, 5.0}) {
    for (double dy : {1.8, 4.2}) {
      const int id = b.NewObject();
      const int wood = b.Wood();
      const int metal = b.Mat(Pattern::kNoise, Gray(0.35), Gray(0.25), 12);
      b.Box({dx, dy, 0.74}, {0.7, 0.4, 0.02}, 0, wood, id);
      for (double lx : {-0.62, 0.62}) {
        for (double ly : {-0.32, 0.32}) b.Box({dx + lx, dy + ly, 0.36}, {0.03, 0.03, 0.36}, 0, metal, id);
      }
      const double toward = dy < 3 ? 1.0 : -1.0;  // desks face the centre aisle
      const int mon = b.NewObject();
      b.Frustum(dx, dy - toward * 0.22, 0.76, 0.08, 0.025, 0.12, metal, mon);
      b.Box({dx, dy - toward * 0.22, 1.06}, {0.28, 0.02, 0.18}, 0, b.Mat(Pattern::kUniform, Gray(0.12), Gray(0.1), 10), mon);
      b.Quad({dx, dy - toward * 0.199, 1.06}, Vector3d(0, toward, 0), Vector3d::UnitX(), 0.26, 0.16, b.Painting(), mon);
      b.Box({dx + b.rng().Uniform(-0.1, 0.1), dy + toward * 0.05, 0.77}, {0.22, 0.07, 0.01}, b.rng().Uniform(-0.1, 0.1),
            b.Mat(Pattern::kNoise, Gray(0.2), Gray(0.5), 30), mon);
      // Chair on the aisle side.
      const int chair = b.NewObject();
      const int cloth = b.Fabric(b.Jitter({0.2, 0.25, 0.45}, 0.15));
      const double cy = dy + toward * 0.65, cx = dx + b.rng().Uniform(-0.2, 0.2);
      b.Frustum(cx, cy, 0.0, 0.28, 0.04, 0.08, metal, chair);
      b.Frustum(cx, cy, 0.08, 0.03, 0.03, 0.36, metal, chair);
      b.Box({cx, cy, 0.47}, {0.24, 0.24, 0.04}, b.rng().Uniform(-0.3, 0.3), cloth, chair);
      b.Box({cx, cy + toward * 0.24, 0.8}, {0.22, 0.03, 0.28}, 0, cloth, chair);
    }
  }
  // Cabinets and a bookshelf along the back wall (y = sy).
  for (int i = 0; i < 3; ++i) {
    b.Box({1.0 + i * 0.85, sy - 0.3, 0.6}, {0.4, 0.28, 0.6}, 0, b.Wood(), b.NewObject());
  }
  {
    const int id = b.NewObject();
    const int wood = b.Wood();
    const double x0 = 4.2, x1 = 6.8, depth = 0.3;
    b.Box({(x0 + x1) / 2, sy - depth / 2, 0.01}, {(x1 - x0) / 2, depth / 2, 0.01}, 0, wood, id);
    for (double z : {0.0, 0.55, 1.1, 1.65}) {
      b.Box({(x0 + x1) / 2, sy - depth / 2, z + 0.02}, {(x1 - x0) / 2, depth / 2, 0.02}, 0, wood, id);
      double x = x0 + 0.05;
      while (z < 1.6 && x < x1 - 0.1) {
        const double w = b.rng().Uniform(0.02, 0.05), h = b.rng().Uniform(0.18, 0.25);
        const int book = b.Mat(b.rng().Uniform() < 0.5 ? Pattern::kPainting : Pattern::kUniform,
                               b.Jitter({0.5, 0.4, 0.3}, 0.3), b.Jitter({0.6, 0.5, 0.4}, 0.3), 20);
        b.Box({x + w, sy - depth / 2 - 0.02, z + 0.04 + h}, {w, 0.11, h}, 0, book, id);
        x += 2 * w + b.rng().Uniform(0.002, 0.02);
      }
    }
  }
  // Plant in the foreground of the suggested stereo view.
  {
    const int id = b.NewObject();
    b.Frustum(1.45, 2.45, 0.0, 0.14, 0.19, 0.45, b.Mat(Pattern::kNoise, {0.6, 0.35, 0.25}, {0.45, 0.25, 0.18}, 10), id);
    const int leaves = b.Mat(Pattern::kNoise, {0.2, 0.45, 0.15}, {0.08, 0.25, 0.06}, 14);
    b.Sphere({1.45, 2.45, 0.85}, 0.3, leaves, id);
    b.Sphere({1.5, 2.35, 1.12}, 0.18, leaves, id);
  }
  b.Light({2.5, 3.0, 2.8}, 0.9, true);
  b.Light({6.0, 3.0, 2.8}, 0.7, false);
  s.ambient = Gray(0.25);
  s.stereo_view = LookAt({0.6, 3.0, 1.35}, {7.5, 3.0, 0.95});
  s.walk_path = {{0.8, 3.0, 0}, {3.8, 3.0, 0}, {6.5, 3.1, 0}};
  s.person_path = {{7.3, 1.0, 0}, {7.3, 5.0, 0}};
  s.orbit_center = {3.75, 3.0, 0.9};
  s.orbit_radius = 2.3;
}

void BuildRoom(Builder& b, Scene& s) {
  const double sx = 5, sy = 4, sz = 2.7;
  const int walls[4] = {b.Plaster({0.8, 0.72, 0.6}), b.Plaster({0.6, 0.7, 0.75}), b.Plaster({0.75, 0.75, 0.7}),
                        b.Plaster({0.7, 0.65, 0.72})};
  b.Room(sx, sy, sz, b.Mat(Pattern::kPlanks, b.Jitter({0.55, 0.4, 0.25}), {0.32, 0.2, 0.12}, 6.0), walls,
         b.Mat(Pattern::kNoise, Gray(0.9), Gray(0.8), 2.5));
  b.Picture({2.5, sy, 1.5}, -Vector3d::UnitY(), 1.2, 0.8);
  b.Picture({sx, 1.5, 1.5}, -Vector3d::UnitX(), 0.9, 0.7);
  // Random boxes on the floor, kept apart and clear of the person's path (y > 3).
  std::vector<Vector3d> placed;
  for (int tries = 0; tries < 200 && placed.size() < 6; ++tries) {
    const Vector3d half(b.rng().Uniform(0.15, 0.4), b.rng().Uniform(0.15, 0.4), b.rng().Uniform(0.12, 0.45));
    const Vector3d c(b.rng().Uniform(1.9, 4.5), b.rng().Uniform(0.5, 2.9), half.z());
    bool ok = true;
    for (const auto& p : placed) ok = ok && (p.head<2>() - c.head<2>()).norm() > 0.9;
    if (!ok) continue;
    placed.push_back(c);
    const double u = b.rng().Uniform();
    const int mat = u < 0.35 ? b.Wood() : u < 0.7 ? b.Painting() : b.Mat(Pattern::kChecker, b.Jitter({0.7, 0.6, 0.3}, 0.2), b.Jitter({0.2, 0.3, 0.5}, 0.2), 8);
    b.Box(c, half, b.rng().Uniform(0, M_PI), mat, b.NewObject());
  }
  // A panel leaning against the side wall and a pedestal with an artefact.
  {
    Primitive p;
    const Vector3d normal = Vector3d(0.3, 1.0, 0).normalized();
    p.shape = Shape::kQuad;
    p.position = {3.2, 0.15, 0.7};
    p.rotation = FrameZ(normal, Vector3d(1, -0.3, 0.0));
    p.rotation = Eigen::AngleAxisd(-0.2, Vector3d::UnitX()).toRotationMatrix() * p.rotation;
    p.size = {0.5, 0.65, 0};
    p.material = b.Painting();
    p.object_id = b.NewObject();
    s.Add(p);
  }
  b.Pedestal(4.3, 3.5, 0.22, 1.0);
  // Foreground box near the suggested stereo view.
  b.Box({1.3, 1.55, 0.5}, {0.2, 0.25, 0.5}, 0.3, b.Wood(), b.NewObject());
  b.Light({2.5, 2.0, 2.6}, 1.0, true);
  b.Light({0.5, 3.5, 2.4}, 0.4, false);
  s.ambient = Gray(0.22);
  s.stereo_view = LookAt({0.4, 2.0, 1.2}, {5.0, 2.2, 0.7});
  s.walk_path = {{0.6, 2.0, 0}, {2.5, 2.4, 0}, {4.2, 2.0, 0}};
  s.person_path = {{1.0, 3.45, 0}, {3.6, 3.45, 0}};
  s.orbit_center = {2.8, 1.9, 0.6};
  s.orbit_radius = 1.0;
}

}  // namespace

int Scene::AddMaterial(const Material& m) {
  materials.push_back(m);
  return static_cast<int>(materials.size()) - 1;
}

void SceneOptions::Check() const {
  ProblemList problems("scene options");
  problems.Require(std::isfinite(light_intensity) && light_intensity > 0, "light_intensity must be > 0");
  problems.ThrowIfAny();
}

Eigen::Isometry3d LookAt(const Vector3d& eye, const Vector3d& target) {
  const Vector3d z = (target - eye).normalized();
  Vector3d x = z.cross(Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Vector3d::UnitX();  // looking straight up/down
  x.normalize();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear().col(0) = x;
  pose.linear().col(1) = z.cross(x);
  pose.linear().col(2) = z;
  pose.translation() = eye;
  return pose;
}

Scene MakeScene(const SceneOptions& options) {
  options.Check();
  Scene scene;
  scene.name = ToString(options.kind);
  Builder builder(scene, options);
  switch (options.kind) {
    case SceneKind::kGallery: BuildGallery(builder, scene); break;
    case SceneKind::kOffice: BuildOffice(builder, scene); break;
    case SceneKind::kRoom: BuildRoom(builder, scene); break;
  }
  if (options.texture == TextureMode::kPoor) {
    // Low texture: nearly uniform surfaces; only shading and object outlines remain.
    for (auto& m : scene.materials) m.contrast *= 0.06;
  }
  return scene;
}

namespace {
constexpr std::array<EnumName<SceneKind>, 3> kSceneNames{{{SceneKind::kRoom, "room"}, {SceneKind::kGallery, "gallery"}, {SceneKind::kOffice, "office"}}};
constexpr std::array<EnumName<TextureMode>, 2> kTextureNames{{{TextureMode::kRich, "rich"}, {TextureMode::kPoor, "poor"}}};
}  // namespace

SceneKind ParseSceneKind(const std::string& name) { return ParseEnum(kSceneNames, name, "scene"); }
TextureMode ParseTextureMode(const std::string& name) { return ParseEnum(kTextureNames, name, "texture mode"); }
std::string ToString(SceneKind kind) { return EnumToString(kSceneNames, kind); }
std::string ToString(TextureMode mode) { return EnumToString(kTextureNames, mode); }

}  // namespace vitrine::synth
