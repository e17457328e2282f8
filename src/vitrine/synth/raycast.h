#pragma once
// CPU ray caster for synth::Scene: a small BVH over analytic primitives,
// nearest-hit and any-hit queries, and view-independent Lambertian shading.
#include <Eigen/Core>
#include <limits>
#include <vector>

#include "vitrine/synth/scene.h"

namespace vitrine::synth {

struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;  // need not be unit length: t is in units of |direction|
};

struct Hit {
  double t = std::numeric_limits<double>::infinity();
  int primitive = -1;
  Eigen::Vector3d point;   // world
  Eigen::Vector3d normal;  // world, unit, facing the ray origin
  Eigen::Vector3d local;   // hit point in the primitive's frame (texture coordinates)
  bool valid() const { return primitive >= 0; }
};

class RayCaster {
 public:
  explicit RayCaster(const Scene& scene);  // keeps a reference: `scene` must outlive the caster

  // Nearest hit with t in (t_min, t_max).
  Hit Intersect(const Ray& ray, double t_min = 0.0, double t_max = std::numeric_limits<double>::infinity()) const;
  // True when anything is hit with t in (t_min, t_max) (early exit: for shadow and visibility rays).
  bool Occluded(const Ray& ray, double t_min, double t_max) const;

  // Linear RGB radiance leaving the hit point (albedo x (ambient + direct light)).
  // Depends only on the point, never on the viewing ray, so every camera sees the same colour.
  // `footprint`: size of a pixel on the surface in metres (texture anti-aliasing), 0 = full detail.
  Eigen::Vector3d Shade(const Hit& hit, double light_scale = 1.0, bool shadows = true, double footprint = 0) const;

  int object_id(const Hit& hit) const { return scene_.primitives[hit.primitive].object_id; }
  const Scene& scene() const { return scene_; }

 private:
  struct Node {
    Eigen::Vector3d lo, hi;
    int left = -1, right = -1;  // children; -1 for leaves
    int first = 0, count = 0;   // range in order_ for leaves
  };
  int Build(int begin, int end, int depth);
  template <bool kAnyHit>
  bool Traverse(const Ray& ray, double t_min, double t_max, Hit* hit) const;

  const Scene& scene_;
  std::vector<Eigen::Vector3d> lo_, hi_;  // world bounds per primitive
  std::vector<int> order_;
  std::vector<Node> nodes_;
};

}  // namespace vitrine::synth
