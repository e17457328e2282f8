#include "vitrine/synth/raycast.h"

#include <gtest/gtest.h>

#include <cmath>

namespace vitrine::synth {
namespace {

using Eigen::Vector3d;

Scene OnePrimitive(Shape shape, const Vector3d& size, const Eigen::Matrix3d& rotation = Eigen::Matrix3d::Identity(),
                   const Vector3d& position = Vector3d::Zero()) {
  Scene s;
  s.AddMaterial(Material{});
  Primitive p;
  p.shape = shape;
  p.size = size;
  p.rotation = rotation;
  p.position = position;
  s.Add(p);
  return s;
}

TEST(SynthRayCast, SphereBoxFrustumQuadDistancesAndNormals) {
  {
    const Scene s = OnePrimitive(Shape::kSphere, Vector3d::Constant(0.5), Eigen::Matrix3d::Identity(), {0, 0, 3});
    const RayCaster rc(s);
    const Hit h = rc.Intersect({Vector3d::Zero(), Vector3d(0, 0, 2)});  // |d| = 2: t in units of d
    ASSERT_TRUE(h.valid());
    EXPECT_NEAR(h.t, 1.25, 1e-12);
    EXPECT_NEAR((h.normal - Vector3d(0, 0, -1)).norm(), 0, 1e-12);
    EXPECT_FALSE(rc.Intersect({Vector3d::Zero(), Vector3d(1, 0, 0)}).valid());
  }
  {
    // Box rotated by 90 degrees about z: half extents (1, 0.2, 0.3) become (0.2, 1, 0.3) in the world.
    const Eigen::Matrix3d rz = Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitZ()).toRotationMatrix();
    const Scene s = OnePrimitive(Shape::kBox, {1, 0.2, 0.3}, rz, {5, 0, 0});
    const RayCaster rc(s);
    const Hit h = rc.Intersect({Vector3d::Zero(), Vector3d::UnitX()});
    ASSERT_TRUE(h.valid());
    EXPECT_NEAR(h.t, 4.8, 1e-12);
    EXPECT_NEAR((h.normal - Vector3d(-1, 0, 0)).norm(), 0, 1e-12);
    EXPECT_TRUE(rc.Intersect({Vector3d(0, 0.9, 0), Vector3d::UnitX()}).valid());
    EXPECT_FALSE(rc.Intersect({Vector3d(0, 1.1, 0), Vector3d::UnitX()}).valid());
    EXPECT_TRUE(rc.Occluded({Vector3d::Zero(), Vector3d::UnitX()}, 0, 10));
    EXPECT_FALSE(rc.Occluded({Vector3d::Zero(), Vector3d::UnitX()}, 0, 4.7));
  }
  {
    // Cone frustum radius 1 at z = -1 down to 0 at z = +1, seen from the side at height 0: radius 0.5.
    const Scene s = OnePrimitive(Shape::kFrustum, {1.0, 0.0, 1.0});
    const RayCaster rc(s);
    const Hit side = rc.Intersect({Vector3d(-3, 0, 0), Vector3d::UnitX()});
    ASSERT_TRUE(side.valid());
    EXPECT_NEAR(side.t, 2.5, 1e-12);
    // Side normal tilts up: the gradient of x^2+y^2-(r(z))^2 is (x, y, -k r) with k = -1/2.
    EXPECT_NEAR((side.normal - Vector3d(-1, 0, 0.5).normalized()).norm(), 0, 1e-12);
    const Hit cap = rc.Intersect({Vector3d(0.3, 0, -5), Vector3d::UnitZ()});
    ASSERT_TRUE(cap.valid());
    EXPECT_NEAR(cap.t, 4.0, 1e-12);
    EXPECT_NEAR((cap.normal - Vector3d(0, 0, -1)).norm(), 0, 1e-12);
  }
  {
    const Scene s = OnePrimitive(Shape::kQuad, {1, 2, 0}, Eigen::Matrix3d::Identity(), {0, 0, 1});
    const RayCaster rc(s);
    const Hit below = rc.Intersect({Vector3d(0.5, 1.5, 0), Vector3d::UnitZ()});
    ASSERT_TRUE(below.valid());
    EXPECT_NEAR(below.t, 1.0, 1e-12);
    EXPECT_NEAR((below.normal - Vector3d(0, 0, -1)).norm(), 0, 1e-12) << "two-sided: faces the viewer";
    EXPECT_FALSE(rc.Intersect({Vector3d(1.5, 0, 0), Vector3d::UnitZ()}).valid());
  }
}

TEST(SynthRayCast, BvhFindsTheNearestOfManyPrimitives) {
  Scene s;
  s.AddMaterial(Material{});
  for (int i = 0; i < 50; ++i) {
    Primitive p;
    p.shape = Shape::kSphere;
    p.size = Vector3d::Constant(0.2);
    p.position = {1.0 + i, 0.01 * i, 0};
    p.object_id = i;
    s.Add(p);
  }
  const RayCaster rc(s);
  // From far +x looking back: the last sphere is the nearest.
  const Hit h = rc.Intersect({Vector3d(100, 0.49, 0), Vector3d(-1, 0, 0)});
  ASSERT_TRUE(h.valid());
  EXPECT_EQ(rc.object_id(h), 49);
  for (int i = 0; i < 50; ++i) {
    const Hit hi = rc.Intersect({Vector3d(1.0 + i, 0.01 * i, 5), Vector3d(0, 0, -1)});
    ASSERT_TRUE(hi.valid()) << i;
    EXPECT_EQ(rc.object_id(hi), i);
    EXPECT_NEAR(hi.t, 4.8, 1e-12);
  }
}

TEST(SynthRayCast, ShadingIsViewIndependentAndShadowed) {
  Scene s = OnePrimitive(Shape::kQuad, {5, 5, 0});  // floor at z = 0
  Primitive blocker;
  blocker.shape = Shape::kSphere;
  blocker.size = Vector3d::Constant(0.3);
  blocker.position = {0, 0, 1};
  s.Add(blocker);
  PointLight light;
  light.position = {0, 0, 2};
  s.lights.push_back(light);
  const RayCaster rc(s);
  const Vector3d target(1.5, 1, 0);
  const Hit a = rc.Intersect({Vector3d(1, 1, 3), target - Vector3d(1, 1, 3)});
  const Hit b = rc.Intersect({Vector3d(4, -2, 1), target - Vector3d(4, -2, 1)});
  ASSERT_TRUE(a.valid() && b.valid());
  EXPECT_NEAR((a.point - b.point).norm(), 0, 1e-12);
  EXPECT_NEAR((rc.Shade(a) - rc.Shade(b)).norm(), 0, 1e-12) << "same point, same colour from any view";
  // The point under the sphere is in its shadow: only ambient light remains.
  const Hit under = rc.Intersect({Vector3d(3, 0, 0.2), Vector3d(0.05, 0, 0) - Vector3d(3, 0, 0.2)});  // passes below the sphere
  ASSERT_TRUE(under.valid());
  const Vector3d lit = rc.Shade(under, 1.0, false), shadowed = rc.Shade(under, 1.0, true);
  EXPECT_GT(lit.x(), shadowed.x() * 1.5);
}

}  // namespace
}  // namespace vitrine::synth
