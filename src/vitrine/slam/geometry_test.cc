#include "vitrine/slam/geometry.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <random>
#include <set>
#include <stdexcept>

#include "vitrine/core/error.h"

namespace vitrine::slam {
namespace {

constexpr double kPi = 3.14159265358979323846;

PinholeCamera TestCamera() {
  PinholeCamera c;
  c.fx = 520;
  c.fy = 515;
  c.cx = 320;
  c.cy = 240;
  c.width = 640;
  c.height = 480;
  return c;
}

double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / kPi;
}

Eigen::Isometry3d MakePose(double angle_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
  p.linear() = Eigen::AngleAxisd(angle_deg * kPi / 180, axis.normalized()).toRotationMatrix();
  p.translation() = t;
  return p;
}

// World points in front of `camera_from_world` (depth 3..9 m), all inside the image.
std::vector<Eigen::Vector3d> PointsInView(const Eigen::Isometry3d& camera_from_world, const PinholeCamera& cam, int n,
                                          std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> points;
  const Eigen::Isometry3d world_from_camera = camera_from_world.inverse();
  while (static_cast<int>(points.size()) < n) {
    const double z = 3 + 6 * u(rng);
    const Eigen::Vector3d pc = cam.Backproject(20 + u(rng) * (cam.width - 40), 20 + u(rng) * (cam.height - 40), z);
    points.push_back(world_from_camera * pc);
  }
  return points;
}

struct PnpScene {
  Eigen::Isometry3d truth;
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> pixels;
  std::set<int> outliers;
};

// 0.5 px noise; `outlier_fraction` of the pixels moved to a random place >= 20 px away.
PnpScene MakePnpScene(int n, double outlier_fraction, unsigned seed) {
  const PinholeCamera cam = TestCamera();
  std::mt19937 rng(seed);
  PnpScene s;
  s.truth = MakePose(12, {0.2, 1, 0.1}, {0.3, -0.2, 1.1});
  s.world = PointsInView(s.truth, cam, n, rng);
  std::normal_distribution<double> noise(0, 0.5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d ideal = cam.Project(s.truth * s.world[i]);
    s.pixels.push_back(ideal + Eigen::Vector2d(noise(rng), noise(rng)));
  }
  const int num_out = static_cast<int>(std::lround(outlier_fraction * n));
  while (static_cast<int>(s.outliers.size()) < num_out) {
    const int i = static_cast<int>(u(rng) * n);
    if (s.outliers.count(i)) continue;
    const Eigen::Vector2d ideal = cam.Project(s.truth * s.world[i]);
    Eigen::Vector2d p;
    do p = {u(rng) * cam.width, u(rng) * cam.height};
    while ((p - ideal).norm() < 20);
    s.pixels[i] = p;
    s.outliers.insert(i);
  }
  return s;
}

TEST(SolvePnpRansac, RecoversPoseAndFindsOutliers) {
  const PnpScene s = MakePnpScene(300, 0.3, 7);
  const auto result = SolvePnpRansac(s.world, s.pixels, TestCamera());
  ASSERT_TRUE(result.has_value());
  EXPECT_LT(RotationErrorDeg(result->camera_from_world.linear(), s.truth.linear()), 0.05);
  EXPECT_LT((result->camera_from_world.translation() - s.truth.translation()).norm(), 0.01);
  std::vector<int> expected;
  for (int i = 0; i < 300; ++i)
    if (!s.outliers.count(i)) expected.push_back(i);
  EXPECT_EQ(result->inliers, expected);
}

TEST(SolvePnpRansac, SameSeedSameResultOtherSeedSamePose) {
  const PnpScene s = MakePnpScene(200, 0.3, 11);
  PnpOptions options;
  options.seed = 42;
  const auto a = SolvePnpRansac(s.world, s.pixels, TestCamera(), options);
  const auto b = SolvePnpRansac(s.world, s.pixels, TestCamera(), options);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->camera_from_world.matrix(), b->camera_from_world.matrix());  // bit for bit
  EXPECT_EQ(a->inliers, b->inliers);
  options.seed = 43;
  const auto c = SolvePnpRansac(s.world, s.pixels, TestCamera(), options);
  ASSERT_TRUE(c);
  EXPECT_LT(RotationErrorDeg(c->camera_from_world.linear(), s.truth.linear()), 0.05);
  EXPECT_EQ(c->inliers, a->inliers);
}

TEST(SolvePnpRansac, RestoresOpenCvRng) {
  const PnpScene s = MakePnpScene(60, 0.1, 3);
  cv::theRNG().state = 123456789;
  ASSERT_TRUE(SolvePnpRansac(s.world, s.pixels, TestCamera()));
  EXPECT_EQ(cv::theRNG().state, 123456789u);
}

TEST(SolvePnpRansac, TooFewPointsOrInliersGiveNothing) {
  const PnpScene few = MakePnpScene(8, 0, 5);
  EXPECT_FALSE(SolvePnpRansac(few.world, few.pixels, TestCamera()).has_value());  // min_inliers 12
  PnpOptions options;
  options.min_inliers = 200;
  const PnpScene s = MakePnpScene(250, 0.3, 5);  // 175 inliers
  EXPECT_FALSE(SolvePnpRansac(s.world, s.pixels, TestCamera(), options).has_value());
}

TEST(SolvePnpRansac, RejectsBadInput) {
  const PnpScene s = MakePnpScene(20, 0, 5);
  std::vector<Eigen::Vector2d> short_pixels(s.pixels.begin(), s.pixels.end() - 1);
  EXPECT_THROW(SolvePnpRansac(s.world, short_pixels, TestCamera()), std::invalid_argument);
  PnpOptions bad;
  bad.confidence = 1;
  EXPECT_THROW(SolvePnpRansac(s.world, s.pixels, TestCamera(), bad), OptionsError);
}

TEST(TriangulatePoint, NoiselessPointIsExact) {
  const PinholeCamera cam = TestCamera();
  const Eigen::Vector3d X(0.4, -0.3, 5.2);
  const std::vector<Eigen::Isometry3d> poses = {MakePose(0, {0, 1, 0}, {0, 0, 0}), MakePose(3, {0, 1, 0}, {-0.3, 0, 0}),
                                                MakePose(-4, {0.3, 1, 0}, {0.25, 0.1, -0.2})};
  std::vector<Eigen::Vector2d> pixels;
  for (const auto& p : poses) pixels.push_back(cam.Project(p * X));
  const auto result = TriangulatePoint(poses, pixels, cam);
  ASSERT_TRUE(result);
  EXPECT_LT((*result - X).norm(), 1e-9);
  // Two views suffice.
  const auto two = TriangulatePoint({poses[0], poses[1]}, {pixels[0], pixels[1]}, cam);
  ASSERT_TRUE(two);
  EXPECT_LT((*two - X).norm(), 1e-9);
}

TEST(TriangulatePoint, NoisyPixelsGiveTheReprojectionOptimum) {
  const PinholeCamera cam = TestCamera();
  const Eigen::Vector3d X(-0.5, 0.2, 4.0);
  std::vector<Eigen::Isometry3d> poses;
  std::vector<Eigen::Vector2d> pixels;
  for (int i = 0; i < 5; ++i) {
    poses.push_back(MakePose(2.0 * i, {0, 1, 0}, {-0.15 * i, 0.02 * i, 0}));
    pixels.push_back(cam.Project(poses.back() * X) + Eigen::Vector2d(i % 2 ? 0.4 : -0.4, i % 3 ? 0.3 : -0.5));
  }
  const auto result = TriangulatePoint(poses, pixels, cam);
  ASSERT_TRUE(result);
  EXPECT_LT((*result - X).norm(), 0.05);
  // Gauss-Newton converged: the reprojection gradient vanishes.
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  const double h = 1e-6;
  auto cost = [&](const Eigen::Vector3d& x) {
    double c = 0;
    for (int i = 0; i < 5; ++i) c += (cam.Project(poses[i] * x) - pixels[i]).squaredNorm();
    return c;
  };
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d(a) = h;
    g(a) = (cost(*result + d) - cost(*result - d)) / (2 * h);
  }
  EXPECT_LT(g.norm(), 1e-3);
}

TEST(TriangulatePoint, ParallelRaysGiveNothing) {
  const PinholeCamera cam = TestCamera();
  // Second camera 1 m further along the ray: both rays identical.
  const Eigen::Vector3d X(0, 0, 5);
  const std::vector<Eigen::Isometry3d> along = {MakePose(0, {0, 1, 0}, {0, 0, 0}), MakePose(0, {0, 1, 0}, {0, 0, -1})};
  const std::vector<Eigen::Vector2d> px = {cam.Project(along[0] * X), cam.Project(along[1] * X)};
  EXPECT_FALSE(TriangulatePoint(along, px, cam));
  // A far point over a short baseline: 0.06 degrees of parallax, below 1.
  const Eigen::Vector3d far(1, 0, 100);
  const std::vector<Eigen::Isometry3d> side = {MakePose(0, {0, 1, 0}, {0, 0, 0}), MakePose(0, {0, 1, 0}, {-0.1, 0, 0})};
  const std::vector<Eigen::Vector2d> px2 = {cam.Project(side[0] * far), cam.Project(side[1] * far)};
  EXPECT_FALSE(TriangulatePoint(side, px2, cam));
  const auto low = TriangulatePoint(side, px2, cam, 0.01);  // accepted with a lower bound
  ASSERT_TRUE(low);
  EXPECT_LT((*low - far).norm(), 1e-6);
}

TEST(TriangulatePoint, PointBehindTheCamerasGivesNothing) {
  const PinholeCamera cam = TestCamera();
  const std::vector<Eigen::Isometry3d> poses = {MakePose(0, {0, 1, 0}, {0, 0, 0}), MakePose(0, {0, 1, 0}, {-1, 0, 0})};
  const Eigen::Vector3d behind(0.5, 0.1, -5);
  const std::vector<Eigen::Vector2d> px = {cam.Project(poses[0] * behind), cam.Project(poses[1] * behind)};
  EXPECT_FALSE(TriangulatePoint(poses, px, cam));
}

TEST(TriangulatePoint, NeedsTwoViewsAndMatchingSizes) {
  const PinholeCamera cam = TestCamera();
  EXPECT_FALSE(TriangulatePoint({Eigen::Isometry3d::Identity()}, {Eigen::Vector2d(320, 240)}, cam));
  EXPECT_THROW(TriangulatePoint({Eigen::Isometry3d::Identity()}, {}, cam), std::invalid_argument);
}

struct TwoViewScene {
  Eigen::Isometry3d second_from_first;
  std::vector<Eigen::Vector2d> first, second;
  std::set<int> outliers;
};

TwoViewScene MakeTwoViewScene(const Eigen::Isometry3d& second_from_first, int n, double outlier_fraction,
                              unsigned seed) {
  const PinholeCamera cam = TestCamera();
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 0.3);
  std::uniform_real_distribution<double> u(0, 1);
  TwoViewScene s;
  s.second_from_first = second_from_first;
  while (static_cast<int>(s.first.size()) < n) {
    const Eigen::Vector3d X = cam.Backproject(u(rng) * cam.width, u(rng) * cam.height, 2 + 4 * u(rng));
    const Eigen::Vector3d X2 = second_from_first * X;
    if (X2.z() < 0.5) continue;
    const Eigen::Vector2d p2 = cam.Project(X2);
    if (p2.x() < 0 || p2.y() < 0 || p2.x() > cam.width || p2.y() > cam.height) continue;
    s.first.push_back(cam.Project(X) + Eigen::Vector2d(noise(rng), noise(rng)));
    s.second.push_back(p2 + Eigen::Vector2d(noise(rng), noise(rng)));
  }
  const int num_out = static_cast<int>(std::lround(outlier_fraction * n));
  while (static_cast<int>(s.outliers.size()) < num_out) {
    const int i = static_cast<int>(u(rng) * n);
    if (!s.outliers.insert(i).second) continue;
    s.second[i] = {u(rng) * cam.width, u(rng) * cam.height};
  }
  return s;
}

TEST(EstimateRelativePose, RecoversRotationAndTranslationDirection) {
  const Eigen::Isometry3d truth = MakePose(6, {0.1, 1, 0.05}, {-0.5, 0.05, 0.12});
  const TwoViewScene s = MakeTwoViewScene(truth, 300, 0.2, 21);
  const auto result = EstimateRelativePose(s.first, s.second, TestCamera());
  ASSERT_TRUE(result);
  // OpenCV keeps RANSAC's best 5-point model without refining it on all inliers: with 0.3 px noise
  // that is 0.1-0.25 deg off (gcc 0.19, clang 0.23 here); a wrong decomposition is degrees off.
  EXPECT_LT(RotationErrorDeg(result->second_from_first.linear(), truth.linear()), 0.4);
  EXPECT_NEAR(result->second_from_first.translation().norm(), 1.0, 1e-12);
  const double direction_deg =
      std::acos(std::clamp(result->second_from_first.translation().dot(truth.translation().normalized()), -1.0, 1.0)) *
      180 / kPi;
  EXPECT_LT(direction_deg, 2.0);
  // Inliers: almost all good pairs, hardly any outlier (a random pair can fall near its epipolar line).
  int good_found = 0, outliers_kept = 0;
  for (int i : result->inliers) (s.outliers.count(i) ? outliers_kept : good_found)++;
  EXPECT_GE(good_found, 0.95 * (300 - s.outliers.size()));
  EXPECT_LE(outliers_kept, 6);
  // Reproducible.
  const auto again = EstimateRelativePose(s.first, s.second, TestCamera());
  ASSERT_TRUE(again);
  EXPECT_EQ(again->second_from_first.matrix(), result->second_from_first.matrix());
  EXPECT_EQ(again->inliers, result->inliers);
}

TEST(EstimateRelativePose, PureRotationOrTooFewPointsGiveNothing) {
  const TwoViewScene rotation = MakeTwoViewScene(MakePose(8, {0, 1, 0.2}, {0, 0, 0}), 200, 0, 3);
  EXPECT_FALSE(EstimateRelativePose(rotation.first, rotation.second, TestCamera()));
  const TwoViewScene few = MakeTwoViewScene(MakePose(5, {0, 1, 0}, {-0.5, 0, 0}), 20, 0, 3);
  EXPECT_FALSE(EstimateRelativePose(few.first, few.second, TestCamera()));  // min_inliers 30
  EXPECT_THROW(EstimateRelativePose(few.first, {}, TestCamera()), std::invalid_argument);
}

TEST(UndistortPixels, InvertsOpenCvDistortion) {
  const PinholeCamera cam = TestCamera();
  const std::vector<double> distortion = {-0.28, 0.09, 0.001, -0.0005, -0.01};
  std::vector<cv::Point3d> rays;
  std::vector<Eigen::Vector2d> ideal;
  for (int y = 20; y < cam.height; y += 110)
    for (int x = 20; x < cam.width; x += 100) {
      const Eigen::Vector3d r = cam.Backproject(x, y, 1);
      rays.push_back({r.x(), r.y(), r.z()});
      ideal.emplace_back(x, y);
    }
  std::vector<cv::Point2d> distorted;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Mat(cam.K()), distortion, distorted);
  std::vector<Eigen::Vector2d> input;
  for (const auto& p : distorted) input.emplace_back(p.x, p.y);
  const auto out = UndistortPixels(input, cam, distortion);
  ASSERT_EQ(out.size(), ideal.size());
  for (std::size_t i = 0; i < out.size(); ++i) EXPECT_LT((out[i] - ideal[i]).norm(), 1e-4) << i;
  EXPECT_EQ(UndistortPixels(input, cam, {}), input);
  EXPECT_THROW(UndistortPixels(input, cam, {0.1, 0.2}), std::invalid_argument);
}

}  // namespace
}  // namespace vitrine::slam
