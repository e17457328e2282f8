#include "vitrine/synth/raycast.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace vitrine::synth {
namespace {

using Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Local-frame half extents of a primitive's bounding box.
Vector3d LocalHalfExtents(const Primitive& p) {
  switch (p.shape) {
    case Shape::kBox: return p.size;
    case Shape::kSphere: return Vector3d::Constant(p.size.x());
    case Shape::kFrustum: {
      const double r = std::max(p.size.x(), p.size.y());
      return {r, r, p.size.z()};
    }
    case Shape::kQuad: return {p.size.x(), p.size.y(), 1e-6};
  }
  return p.size;
}

struct LocalHit {
  double t = kInf;
  Vector3d normal;  // local, unnormalised
};

// Keeps the smaller valid root.
inline void Consider(double t, double t_min, double t_max, const Vector3d& n, LocalHit* best) {
  if (t > t_min && t < t_max && t < best->t) {
    best->t = t;
    best->normal = n;
  }
}

void IntersectBox(const Vector3d& o, const Vector3d& d, const Vector3d& h, double t_min, double t_max, LocalHit* best) {
  double t_enter = -kInf, t_exit = kInf;
  int enter_axis = 0, exit_axis = 0;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < -h[a] || o[a] > h[a]) return;
      continue;
    }
    const double inv = 1.0 / d[a];
    double t0 = (-h[a] - o[a]) * inv, t1 = (h[a] - o[a]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_enter) {
      t_enter = t0;
      enter_axis = a;
    }
    if (t1 < t_exit) {
      t_exit = t1;
      exit_axis = a;
    }
  }
  if (t_enter > t_exit) return;
  Vector3d n = Vector3d::Zero();
  n[enter_axis] = d[enter_axis] > 0 ? -1 : 1;
  Consider(t_enter, t_min, t_max, n, best);
  Vector3d m = Vector3d::Zero();
  m[exit_axis] = d[exit_axis] > 0 ? 1 : -1;
  Consider(t_exit, t_min, t_max, m, best);
}

void IntersectSphere(const Vector3d& o, const Vector3d& d, double r, double t_min, double t_max, LocalHit* best) {
  const double a = d.squaredNorm(), b = o.dot(d), c = o.squaredNorm() - r * r;
  const double disc = b * b - a * c;
  if (disc < 0) return;
  const double s = std::sqrt(disc);
  // Numerically stable roots.
  const double q = b > 0 ? -(b + s) : -(b - s);
  const double t0 = q / a, t1 = q != 0 ? c / q : t0;
  Consider(std::min(t0, t1), t_min, t_max, o + std::min(t0, t1) * d, best);
  Consider(std::max(t0, t1), t_min, t_max, o + std::max(t0, t1) * d, best);
}

// Capped frustum along local z in [-h, h], radius r0 at -h and r1 at +h.
void IntersectFrustum(const Vector3d& o, const Vector3d& d, double r0, double r1, double h, double t_min, double t_max,
                      LocalHit* best) {
  const double k = (r1 - r0) / (2 * h), m = 0.5 * (r0 + r1);
  // x^2 + y^2 = (m + k z)^2
  const double rz_o = m + k * o.z();
  const double a = d.x() * d.x() + d.y() * d.y() - k * k * d.z() * d.z();
  const double b = o.x() * d.x() + o.y() * d.y() - k * rz_o * d.z();
  const double c = o.x() * o.x() + o.y() * o.y() - rz_o * rz_o;
  auto side = [&](double t) {
    if (!(t > t_min && t < t_max && t < best->t)) return;
    const Vector3d p = o + t * d;
    if (p.z() < -h || p.z() > h) return;
    Consider(t, t_min, t_max, Vector3d(p.x(), p.y(), -k * (m + k * p.z())), best);
  };
  if (std::abs(a) > 1e-15) {
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double s = std::sqrt(disc);
      side((-b - s) / a);
      side((-b + s) / a);
    }
  } else if (std::abs(b) > 1e-15) {
    side(-c / (2 * b));
  }
  if (d.z() != 0) {
    for (int end = 0; end < 2; ++end) {
      const double z = end ? h : -h, r = end ? r1 : r0;
      const double t = (z - o.z()) / d.z();
      const Vector3d p = o + t * d;
      if (p.x() * p.x() + p.y() * p.y() <= r * r) Consider(t, t_min, t_max, Vector3d(0, 0, end ? 1 : -1), best);
    }
  }
}

void IntersectQuad(const Vector3d& o, const Vector3d& d, double hx, double hy, double t_min, double t_max, LocalHit* best) {
  if (d.z() == 0) return;
  const double t = -o.z() / d.z();
  if (!(t > t_min && t < t_max && t < best->t)) return;
  const Vector3d p = o + t * d;
  if (std::abs(p.x()) <= hx && std::abs(p.y()) <= hy) Consider(t, t_min, t_max, Vector3d::UnitZ(), best);
}

inline LocalHit IntersectPrimitive(const Primitive& p, const Ray& ray, double t_min, double t_max, Vector3d* o_local,
                                   Vector3d* d_local) {
  const Eigen::Matrix3d rt = p.rotation.transpose();
  const Vector3d o = rt * (ray.origin - p.position), d = rt * ray.direction;
  LocalHit best;
  best.t = kInf;
  switch (p.shape) {
    case Shape::kBox: IntersectBox(o, d, p.size, t_min, t_max, &best); break;
    case Shape::kSphere: IntersectSphere(o, d, p.size.x(), t_min, t_max, &best); break;
    case Shape::kFrustum: IntersectFrustum(o, d, p.size.x(), p.size.y(), p.size.z(), t_min, t_max, &best); break;
    case Shape::kQuad: IntersectQuad(o, d, p.size.x(), p.size.y(), t_min, t_max, &best); break;
  }
  *o_local = o;
  *d_local = d;
  return best;
}

// Slab test of a ray against a box; returns the entry distance or +inf.
inline bool HitsBox(const Vector3d& o, const Vector3d& inv_d, const Vector3d& lo, const Vector3d& hi, double t_min,
                    double t_max) {
  double t0 = t_min, t1 = t_max;
  for (int a = 0; a < 3; ++a) {
    double near = (lo[a] - o[a]) * inv_d[a], far = (hi[a] - o[a]) * inv_d[a];
    if (near > far) std::swap(near, far);
    // NaN (0 * inf on a slab boundary) must not reject: fmax/fmin ignore NaN.
    t0 = std::fmax(t0, near);
    t1 = std::fmin(t1, far);
    if (t0 > t1) return false;
  }
  return true;
}

}  // namespace

RayCaster::RayCaster(const Scene& scene) : scene_(scene) {
  const int n = static_cast<int>(scene.primitives.size());
  lo_.resize(n);
  hi_.resize(n);
  for (int i = 0; i < n; ++i) {
    const Primitive& p = scene.primitives[i];
    const Vector3d half = p.rotation.cwiseAbs() * LocalHalfExtents(p);
    lo_[i] = p.position - half - Vector3d::Constant(1e-9);
    hi_[i] = p.position + half + Vector3d::Constant(1e-9);
  }
  order_.resize(n);
  std::iota(order_.begin(), order_.end(), 0);
  nodes_.reserve(2 * n + 1);
  if (n > 0) Build(0, n, 0);
}

int RayCaster::Build(int begin, int end, int depth) {
  Node node;
  node.lo = Vector3d::Constant(kInf);
  node.hi = Vector3d::Constant(-kInf);
  for (int i = begin; i < end; ++i) {
    node.lo = node.lo.cwiseMin(lo_[order_[i]]);
    node.hi = node.hi.cwiseMax(hi_[order_[i]]);
  }
  const int index = static_cast<int>(nodes_.size());
  nodes_.push_back(node);
  if (end - begin <= 2 || depth > 40) {
    nodes_[index].first = begin;
    nodes_[index].count = end - begin;
    return index;
  }
  // Median split of centroids along the widest centroid axis (stable: deterministic order).
  Vector3d clo = Vector3d::Constant(kInf), chi = Vector3d::Constant(-kInf);
  for (int i = begin; i < end; ++i) {
    const Vector3d c = 0.5 * (lo_[order_[i]] + hi_[order_[i]]);
    clo = clo.cwiseMin(c);
    chi = chi.cwiseMax(c);
  }
  int axis = 0;
  (chi - clo).maxCoeff(&axis);
  const int mid = (begin + end) / 2;
  std::stable_sort(order_.begin() + begin, order_.begin() + end, [&](int a, int b) {
    return lo_[a][axis] + hi_[a][axis] < lo_[b][axis] + hi_[b][axis];
  });
  const int left = Build(begin, mid, depth + 1);
  const int right = Build(mid, end, depth + 1);
  nodes_[index].left = left;
  nodes_[index].right = right;
  return index;
}

template <bool kAnyHit>
bool RayCaster::Traverse(const Ray& ray, double t_min, double t_max, Hit* hit) const {
  if (nodes_.empty()) return false;
  const Vector3d inv_d = ray.direction.cwiseInverse();
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  double best_t = t_max;
  int best_prim = -1;
  Vector3d best_normal = Vector3d::Zero(), best_o = Vector3d::Zero(), best_d = Vector3d::Zero();
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (!HitsBox(ray.origin, inv_d, node.lo, node.hi, t_min, best_t)) continue;
    if (node.left < 0) {
      for (int k = node.first; k < node.first + node.count; ++k) {
        const int pi = order_[k];
        Vector3d o, d;
        const LocalHit lh = IntersectPrimitive(scene_.primitives[pi], ray, t_min, best_t, &o, &d);
        if (lh.t < best_t) {
          if (kAnyHit) return true;
          best_t = lh.t;
          best_prim = pi;
          best_normal = lh.normal;
          best_o = o;
          best_d = d;
        }
      }
    } else {
      stack[top++] = node.right;
      stack[top++] = node.left;
    }
  }
  if (best_prim < 0) return false;
  if (hit) {
    const Primitive& p = scene_.primitives[best_prim];
    hit->t = best_t;
    hit->primitive = best_prim;
    hit->point = ray.origin + best_t * ray.direction;
    hit->local = best_o + best_t * best_d;
    Vector3d n = (p.rotation * best_normal).normalized();
    if (n.dot(ray.direction) > 0) n = -n;  // two-sided quads; inside views of solids
    hit->normal = n;
  }
  return true;
}

Hit RayCaster::Intersect(const Ray& ray, double t_min, double t_max) const {
  Hit hit;
  Traverse<false>(ray, t_min, t_max, &hit);
  return hit;
}

bool RayCaster::Occluded(const Ray& ray, double t_min, double t_max) const { return Traverse<true>(ray, t_min, t_max, nullptr); }

Eigen::Vector3d RayCaster::Shade(const Hit& hit, double light_scale, bool shadows, double footprint) const {
  const Primitive& p = scene_.primitives[hit.primitive];
  const Vector3d albedo = EvaluateAlbedo(scene_.materials[p.material], hit.local + p.texture_offset, footprint);
  Vector3d irradiance = scene_.ambient;
  for (const PointLight& light : scene_.lights) {
    const Vector3d to_light = light.position - hit.point;
    const double dist = to_light.norm();
    const double cos_theta = hit.normal.dot(to_light) / dist;
    if (cos_theta <= 0) continue;
    if (shadows && light.shadows) {
      // Start a little off the surface so the ray does not hit its own origin.
      const Ray shadow{hit.point + hit.normal * 1e-6, to_light};
      if (Occluded(shadow, 1e-9, 1.0 - 1e-6)) continue;
    }
    const double falloff = 1.0 / (1.0 + (dist / light.falloff) * (dist / light.falloff));
    irradiance += light.intensity * (light_scale * cos_theta * falloff);
  }
  return albedo.cwiseProduct(irradiance);
}

}  // namespace vitrine::synth
