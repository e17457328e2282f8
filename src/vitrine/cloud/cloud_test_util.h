#pragma once
// Test helpers shared by the cloud I/O tests (header only; tests include it).
#include <gtest/gtest.h>

#include <random>

#include "vitrine/cloud/point_cloud.h"

namespace vitrine::cloud::test {

// Seeded random points in [-5, 5]^3 with optional unit normals and colours. With
// `extreme_colors`, the first two colours are black and white (PCD packs them to +0.0f
// and the largest packed subnormal: the edge cases of the float rgb field).
inline PointCloud RandomCloud(std::size_t n, bool normals, bool colors, unsigned seed = 1, bool extreme_colors = false) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> pos(-5, 5);
  std::uniform_int_distribution<int> c(0, 255);
  PointCloud cloud;
  for (std::size_t i = 0; i < n; ++i) {
    cloud.points.emplace_back(pos(rng), pos(rng), pos(rng));
    if (normals) cloud.normals.push_back(Eigen::Vector3f(pos(rng), pos(rng), pos(rng)).normalized());
    if (colors) cloud.colors.push_back({static_cast<std::uint8_t>(c(rng)), static_cast<std::uint8_t>(c(rng)),
                                        static_cast<std::uint8_t>(c(rng))});
  }
  if (extreme_colors && colors && n >= 2) {
    cloud.colors[0] = {0, 0, 0};
    cloud.colors[1] = {255, 255, 255};
  }
  return cloud;
}

// Same points, colours and normals, bit for bit, in the same order.
inline void ExpectSameCloud(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.colors.size(), b.colors.size());
  ASSERT_EQ(a.normals.size(), b.normals.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.points[i], b.points[i]) << i;
    if (a.HasColors()) {
      ASSERT_EQ(a.colors[i], b.colors[i]) << i;
    }
    if (a.HasNormals()) {
      ASSERT_EQ(a.normals[i], b.normals[i]) << i;
    }
  }
}

}  // namespace vitrine::cloud::test
