#include "vitrine/slam/bundle_adjustment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <stdexcept>

#include "vitrine/core/error.h"

namespace vitrine::slam {
namespace {

constexpr double kPi = 3.14159265358979323846;

PinholeCamera TestCamera() {
  PinholeCamera c;
  c.fx = 500;
  c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  c.width = 640;
  c.height = 480;
  return c;
}

double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / kPi;
}

Eigen::Isometry3d Perturb(const Eigen::Isometry3d& pose, double angle_deg, double metres, std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  Eigen::Isometry3d out = pose;
  out.linear() = Eigen::AngleAxisd(angle_deg * kPi / 180, axis).toRotationMatrix() * pose.linear();
  out.translation() += metres * dir;
  return out;
}

// Whitened squared error of one observation (test-side reference implementation).
double Chi2(const BundleProblem& p, const Observation& o) {
  const Eigen::Vector3d pc = p.poses[o.pose] * p.points[o.point];
  const Eigen::Vector2d px = p.camera.Project(pc);
  double e = (px - o.pixel).squaredNorm();
  if (std::isfinite(o.right_u)) {
    const double ur = px.x() - p.camera.fx * p.baseline / pc.z();
    e += (ur - o.right_u) * (ur - o.right_u);
  }
  return e / o.sigma2;
}

double Rms(const BundleProblem& p, const std::vector<bool>& use) {
  double sum = 0;
  int components = 0;
  for (std::size_t i = 0; i < p.observations.size(); ++i) {
    if (!use[i]) continue;
    sum += Chi2(p, p.observations[i]);
    components += std::isfinite(p.observations[i].right_u) ? 3 : 2;
  }
  return std::sqrt(sum / components);
}

struct Scene {
  BundleProblem truth;      // exact poses and points, noisy observations
  std::set<int> corrupted;  // observations moved by 15..40 px
};

// `keyframes` cameras on a 2 m sideways path looking at points 3..9 m ahead; each point is
// seen by up to `views` keyframes; 70 % stereo observations, 0.5 px noise, pyramid sigma2.
Scene MakeScene(int keyframes, int num_points, int views, double corrupt_fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.5);
  Scene s;
  BundleProblem& p = s.truth;
  p.camera = TestCamera();
  p.baseline = 0.12;
  for (int k = 0; k < keyframes; ++k) {
    Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
    world_from_camera.linear() =
        Eigen::AngleAxisd((k - keyframes / 2) * 1.5 * kPi / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
    world_from_camera.translation() = Eigen::Vector3d(0.2 * k, 0.02 * std::sin(k), 0.05 * k);
    p.poses.push_back(world_from_camera.inverse());
    p.pose_fixed.push_back(false);
  }
  while (static_cast<int>(p.points.size()) < num_points) {
    const Eigen::Vector3d X(-2.5 + 7 * u(rng), -1.8 + 3.6 * u(rng), 3 + 6 * u(rng));
    std::vector<int> seen;
    for (int k = 0; k < keyframes; ++k) {
      const Eigen::Vector3d pc = p.poses[k] * X;
      const Eigen::Vector2d px = p.camera.Project(pc);
      if (pc.z() > 0.5 && px.x() > 0 && px.y() > 0 && px.x() < p.camera.width && px.y() < p.camera.height)
        seen.push_back(k);
    }
    if (static_cast<int>(seen.size()) < 2) continue;
    std::shuffle(seen.begin(), seen.end(), rng);
    seen.resize(std::min<int>(views, seen.size()));
    const int j = static_cast<int>(p.points.size());
    p.points.push_back(X);
    for (int k : seen) {
      const Eigen::Vector3d pc = p.poses[k] * X;
      Observation o;
      o.pose = k;
      o.point = j;
      const int level = static_cast<int>(u(rng) * 3);
      o.sigma2 = std::pow(1.2, 2 * level);
      const double sigma = std::sqrt(o.sigma2);
      o.pixel = p.camera.Project(pc) + sigma * Eigen::Vector2d(noise(rng), noise(rng));
      if (u(rng) < 0.7) o.right_u = p.camera.Project(pc).x() - p.camera.fx * p.baseline / pc.z() + sigma * noise(rng);
      p.observations.push_back(o);
    }
  }
  // At most one corrupted observation per point, and only on points seen at least 3 times:
  // otherwise which observation is wrong is ambiguous.
  std::vector<int> views_of(p.points.size(), 0);
  for (const auto& o : p.observations) ++views_of[o.point];
  std::vector<char> point_corrupted(p.points.size(), 0);
  const int num_corrupt = static_cast<int>(corrupt_fraction * p.observations.size());
  while (static_cast<int>(s.corrupted.size()) < num_corrupt) {
    const int i = static_cast<int>(u(rng) * p.observations.size());
    const int j = p.observations[i].point;
    if (views_of[j] < 3 || point_corrupted[j]) continue;
    point_corrupted[j] = 1;
    s.corrupted.insert(i);
    const double angle = 2 * kPi * u(rng), r = 15 + 25 * u(rng);
    p.observations[i].pixel += r * Eigen::Vector2d(std::cos(angle), std::sin(angle));
  }
  return s;
}

TEST(SolveBundle, ReachesTheNoiseFloorAndFlagsOutliers) {
  const Scene s = MakeScene(10, 2000, 4, 0.03, 1);
  const int num_obs = static_cast<int>(s.truth.observations.size());
  std::vector<bool> clean(num_obs);
  int components = 0;
  for (int i = 0; i < num_obs; ++i) {
    clean[i] = !s.corrupted.count(i);
    if (clean[i]) components += std::isfinite(s.truth.observations[i].right_u) ? 3 : 2;
  }
  const double truth_rms = Rms(s.truth, clean);
  EXPECT_NEAR(truth_rms, 0.5, 0.01);  // the 0.5 px noise, in sigmas

  BundleProblem p = s.truth;
  p.pose_fixed[0] = p.pose_fixed[1] = true;  // gauge (stereo: the scale is observed)
  // Reference: the same problem started at the truth.
  BundleProblem reference = p;
  const BundleReport reference_report = SolveBundle(reference, {});

  std::mt19937 rng(2);
  for (int k = 2; k < 10; ++k) p.poses[k] = Perturb(p.poses[k], 1.0, 0.05, rng);
  std::normal_distribution<double> n(0, 0.05);
  for (auto& X : p.points) X += Eigen::Vector3d(n(rng), n(rng), n(rng));
  const BundleReport report = SolveBundle(p, {});

  ASSERT_EQ(report.inlier.size(), p.observations.size());
  int clean_flagged = 0;
  for (int i = 0; i < num_obs; ++i) {
    if (!clean[i]) {
      EXPECT_FALSE(report.inlier[i]) << "corrupted observation " << i << " kept";
    }
    clean_flagged += clean[i] && !report.inlier[i];
  }
  // A clean observation can lose to a corrupted one on a point seen 3 times (Huber pulls the
  // point in the first round): rare.
  EXPECT_LE(clean_flagged, 0.001 * num_obs);
  EXPECT_EQ(report.inliers, num_obs - static_cast<int>(s.corrupted.size()) - clean_flagged);
  EXPECT_EQ(report.inlier, reference_report.inlier);
  EXPECT_GT(report.initial_rms_px, 10 * truth_rms);
  // Noise floor: the optimum fits the noise better than the truth by the parameters it
  // absorbs, rms = truth * sqrt(1 - parameters / residual components).
  const int parameters = 8 * 6 + 3 * static_cast<int>(p.points.size());
  const double floor = truth_rms * std::sqrt(1.0 - static_cast<double>(parameters) / components);
  EXPECT_NEAR(report.final_rms_px, floor, 0.03 * floor);
  EXPECT_NEAR(report.final_rms_px, reference_report.final_rms_px, 1e-6);
  std::vector<bool> kept(report.inlier.begin(), report.inlier.end());
  EXPECT_NEAR(report.final_rms_px, Rms(p, kept), 1e-9);
  for (int k = 0; k < 10; ++k) {
    // The same optimum as from the truth, and close to the truth.
    EXPECT_LT(RotationErrorDeg(p.poses[k].linear(), reference.poses[k].linear()), 1e-4) << k;
    EXPECT_LT((p.poses[k].translation() - reference.poses[k].translation()).norm(), 1e-5) << k;
    EXPECT_LT(RotationErrorDeg(p.poses[k].linear(), s.truth.poses[k].linear()), 0.06) << k;
    EXPECT_LT((p.poses[k].inverse().translation() - s.truth.poses[k].inverse().translation()).norm(), 0.01) << k;
  }
  EXPECT_GT(report.iterations, 0);
}

TEST(SolveBundle, FixedPosesAndPointsDoNotMove) {
  const Scene s = MakeScene(5, 300, 3, 0, 3);
  BundleProblem p = s.truth;
  std::mt19937 rng(4);
  for (auto& pose : p.poses) pose = Perturb(pose, 0.5, 0.02, rng);
  p.pose_fixed = {true, false, true, false, false};
  p.point_fixed.assign(p.points.size(), false);
  for (std::size_t j = 0; j < p.points.size(); j += 10) p.point_fixed[j] = true;
  const BundleProblem before = p;
  SolveBundle(p, {});
  EXPECT_EQ(p.poses[0].matrix(), before.poses[0].matrix());
  EXPECT_EQ(p.poses[2].matrix(), before.poses[2].matrix());
  EXPECT_NE(p.poses[1].matrix(), before.poses[1].matrix());
  for (std::size_t j = 0; j < p.points.size(); ++j) {
    if (p.point_fixed[j]) {
      EXPECT_EQ(p.points[j], before.points[j]) << j;
    }
  }
}

TEST(SolveBundle, SameInputSameResult) {
  const Scene s = MakeScene(6, 400, 3, 0.02, 5);
  BundleProblem a = s.truth;
  std::mt19937 rng(6);
  a.pose_fixed[0] = true;
  for (int k = 1; k < 6; ++k) a.poses[k] = Perturb(a.poses[k], 0.5, 0.02, rng);
  BundleProblem b = a;
  const BundleReport ra = SolveBundle(a, {}), rb = SolveBundle(b, {});
  for (int k = 0; k < 6; ++k) EXPECT_EQ(a.poses[k].matrix(), b.poses[k].matrix());
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(ra.inlier, rb.inlier);
  EXPECT_EQ(ra.final_rms_px, rb.final_rms_px);
}

TEST(SolveBundle, ThreadsReachTheSameOptimum) {
  const Scene s = MakeScene(6, 400, 3, 0.02, 5);
  BundleProblem a = s.truth;
  std::mt19937 rng(6);
  a.pose_fixed[0] = true;
  for (int k = 1; k < 6; ++k) a.poses[k] = Perturb(a.poses[k], 0.5, 0.02, rng);
  BundleProblem b = a;
  BundleOptions two;
  two.threads = 2;
  const BundleReport ra = SolveBundle(a, {}), rb = SolveBundle(b, two);
  EXPECT_EQ(ra.inlier, rb.inlier);
  EXPECT_NEAR(ra.final_rms_px, rb.final_rms_px, 1e-6);
  for (int k = 0; k < 6; ++k) EXPECT_LT((a.poses[k].translation() - b.poses[k].translation()).norm(), 1e-6);
}

TEST(SolveBundle, PrintsNothing) {
  const Scene s = MakeScene(4, 200, 3, 0.02, 7);
  BundleProblem p = s.truth;
  p.pose_fixed[0] = true;
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  SolveBundle(p, {});
  std::vector<Eigen::Isometry3d> nodes = {Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity()};
  PoseGraphEdge edge;
  edge.a = 0;
  edge.b = 1;
  edge.a_from_b.translation() = Eigen::Vector3d(1, 0, 0);
  OptimisePoseGraph(nodes, {}, {edge});
  const std::string out = ::testing::internal::GetCapturedStdout();
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(out, "");
  EXPECT_EQ(err, "");
}

TEST(SolveBundle, RejectsInconsistentInput) {
  const Scene s = MakeScene(3, 50, 2, 0, 8);
  BundleProblem p = s.truth;
  p.observations[3].point = static_cast<int>(p.points.size());
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  p = s.truth;
  p.observations[0].pose = -1;
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  p = s.truth;
  p.pose_fixed.pop_back();
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  p = s.truth;
  p.point_fixed.assign(p.points.size() + 1, false);
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  p = s.truth;
  p.baseline = 0;  // stereo observations need a baseline
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  p = s.truth;
  p.observations[1].sigma2 = 0;
  EXPECT_THROW(SolveBundle(p, {}), std::invalid_argument);
  BundleOptions bad;
  bad.outlier_rounds = 0;
  p = s.truth;
  EXPECT_THROW(SolveBundle(p, bad), OptionsError);
}

// One frame against fixed map points: the tracker's pose-only step.
struct PoseScene {
  Eigen::Isometry3d truth;
  std::vector<Eigen::Vector3d> points;
  std::vector<Observation> observations;
  std::set<int> corrupted;
};

PoseScene MakePoseScene(int n, double corrupt_fraction, double stereo_fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.5);
  const PinholeCamera cam = TestCamera();
  PoseScene s;
  s.truth = Eigen::Isometry3d::Identity();
  s.truth.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.1, 1, 0.2).normalized()).toRotationMatrix();
  s.truth.translation() = Eigen::Vector3d(0.4, -0.1, 0.8);
  const Eigen::Isometry3d world_from_camera = s.truth.inverse();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d pc = cam.Backproject(u(rng) * cam.width, u(rng) * cam.height, 1.5 + 8 * u(rng));
    s.points.push_back(world_from_camera * pc);
    Observation o;
    o.point = i;
    const int level = static_cast<int>(u(rng) * 4);
    o.sigma2 = std::pow(1.2, 2 * level);
    const double sigma = std::sqrt(o.sigma2);
    o.pixel = cam.Project(pc) + sigma * Eigen::Vector2d(noise(rng), noise(rng));
    if (u(rng) < stereo_fraction) o.right_u = cam.Project(pc).x() - cam.fx * 0.1 / pc.z() + sigma * noise(rng);
    s.observations.push_back(o);
  }
  const int num_corrupt = static_cast<int>(corrupt_fraction * n);
  while (static_cast<int>(s.corrupted.size()) < num_corrupt) {
    const int i = static_cast<int>(u(rng) * n);
    if (!s.corrupted.insert(i).second) continue;
    const double angle = 2 * kPi * u(rng), r = 10 + 40 * u(rng);
    s.observations[i].pixel += r * Eigen::Vector2d(std::cos(angle), std::sin(angle));
  }
  return s;
}

void ExpectRecovered(const PoseScene& s, double stereo_fraction) {
  std::mt19937 rng(9);
  Eigen::Isometry3d pose = Perturb(s.truth, 1.0, 0.05, rng);
  const PoseOnlyReport report = OptimisePose(pose, s.points, s.observations, TestCamera(), 0.1, {});
  EXPECT_LT(RotationErrorDeg(pose.linear(), s.truth.linear()), 0.03) << stereo_fraction;
  EXPECT_LT((pose.translation() - s.truth.translation()).norm(), 0.003) << stereo_fraction;
  ASSERT_EQ(report.inlier.size(), s.observations.size());
  for (std::size_t i = 0; i < s.observations.size(); ++i)
    EXPECT_EQ(report.inlier[i], !s.corrupted.count(static_cast<int>(i))) << i;
  EXPECT_EQ(report.inliers, static_cast<int>(s.observations.size() - s.corrupted.size()));
  EXPECT_GT(report.final_rms, 0.3);  // 0.5 px noise, in sigmas
  EXPECT_LT(report.final_rms, 0.7);
}

TEST(OptimisePose, RecoversPerturbedPoseAndFlagsOutliers) {
  ExpectRecovered(MakePoseScene(1000, 0.2, 0.6, 10), 0.6);
  ExpectRecovered(MakePoseScene(400, 0.2, 0.0, 11), 0.0);  // monocular only
  ExpectRecovered(MakePoseScene(400, 0.2, 1.0, 12), 1.0);  // stereo only
}

TEST(OptimisePose, RejectsBadObservations) {
  PoseScene s = MakePoseScene(50, 0, 0.5, 13);
  Eigen::Isometry3d pose = s.truth;
  s.observations[4].pose = 1;
  EXPECT_THROW(OptimisePose(pose, s.points, s.observations, TestCamera(), 0.1), std::invalid_argument);
  s.observations[4].pose = 0;
  s.observations[5].point = 50;
  EXPECT_THROW(OptimisePose(pose, s.points, s.observations, TestCamera(), 0.1), std::invalid_argument);
  s.observations[5].point = 5;
  EXPECT_THROW(OptimisePose(pose, s.points, s.observations, TestCamera(), 0.0), std::invalid_argument);
  const PoseOnlyReport none = OptimisePose(pose, s.points, {}, TestCamera(), 0.1);
  EXPECT_EQ(none.inliers, 0);
  EXPECT_EQ(pose.matrix(), s.truth.matrix());
}

// 20 poses on a circle (radius 5 m, facing along the tangent), odometry with a systematic
// yaw and scale drift, plus one exact loop edge 19 -> 0.
struct Loop {
  std::vector<Eigen::Isometry3d> truth, initial;
  std::vector<PoseGraphEdge> edges;
};

Loop MakeLoop() {
  Loop l;
  const int n = 20;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n;
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.linear() = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
    p.translation() = Eigen::Vector3d(5 * std::cos(a), 0.1 * std::sin(3 * a), 5 * std::sin(a));
    l.truth.push_back(p);
  }
  Eigen::Isometry3d drift = Eigen::Isometry3d::Identity();
  drift.linear() = Eigen::AngleAxisd(1.5 * kPi / 180, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  drift.translation() = Eigen::Vector3d(0.03, 0.01, -0.02);
  l.initial.push_back(l.truth[0]);
  for (int i = 0; i + 1 < n; ++i) {
    PoseGraphEdge e;
    e.a = i;
    e.b = i + 1;
    e.a_from_b = l.truth[i].inverse() * l.truth[i + 1] * drift;
    l.edges.push_back(e);
    l.initial.push_back(l.initial.back() * e.a_from_b);
  }
  PoseGraphEdge loop;
  loop.a = n - 1;
  loop.b = 0;
  loop.a_from_b = l.truth[n - 1].inverse() * l.truth[0];
  loop.information *= 10;
  l.edges.push_back(loop);
  return l;
}

double MaxPositionError(const std::vector<Eigen::Isometry3d>& a, const std::vector<Eigen::Isometry3d>& b) {
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, (a[i].translation() - b[i].translation()).norm());
  return worst;
}

TEST(OptimisePoseGraph, ClosesASyntheticLoop) {
  const Loop l = MakeLoop();
  std::vector<Eigen::Isometry3d> poses = l.initial;
  const double before = MaxPositionError(poses, l.truth);
  ASSERT_GT(before, 1.0);  // the drift is large
  const PoseGraphReport report = OptimisePoseGraph(poses, {}, l.edges);
  const double after = MaxPositionError(poses, l.truth);
  EXPECT_LT(after, 0.15 * before) << before << " -> " << after;
  EXPECT_LT(report.final_cost, 0.01 * report.initial_cost);
  EXPECT_GT(report.iterations, 0);
  EXPECT_EQ(poses[0].matrix(), l.initial[0].matrix());  // node 0 held when none is fixed
  for (const auto& p : poses) EXPECT_NEAR(p.linear().determinant(), 1.0, 1e-9);
}

TEST(OptimisePoseGraph, ConsistentMeasurementsAreAFixedPoint) {
  const Loop l = MakeLoop();
  std::vector<PoseGraphEdge> edges = l.edges;
  for (auto& e : edges) e.a_from_b = l.truth[e.a].inverse() * l.truth[e.b];
  std::vector<Eigen::Isometry3d> poses = l.truth;
  std::vector<bool> fixed(poses.size(), false);
  fixed[5] = true;
  const PoseGraphReport report = OptimisePoseGraph(poses, fixed, edges);
  EXPECT_LT(report.initial_cost, 1e-20);
  EXPECT_LT(MaxPositionError(poses, l.truth), 1e-9);
}

TEST(OptimisePoseGraph, FixedNodesDoNotMoveAndHuberWorks) {
  const Loop l = MakeLoop();
  std::vector<Eigen::Isometry3d> poses = l.initial;
  std::vector<bool> fixed(poses.size(), false);
  fixed[0] = fixed[10] = true;
  PoseGraphOptions options;
  options.huber = 1.0;
  OptimisePoseGraph(poses, fixed, l.edges, options);
  EXPECT_EQ(poses[0].matrix(), l.initial[0].matrix());
  EXPECT_EQ(poses[10].matrix(), l.initial[10].matrix());
  EXPECT_NE(poses[5].matrix(), l.initial[5].matrix());
}

TEST(OptimisePoseGraph, RejectsInconsistentInput) {
  const Loop l = MakeLoop();
  std::vector<Eigen::Isometry3d> poses = l.initial;
  std::vector<PoseGraphEdge> edges = l.edges;
  edges[3].b = 20;
  EXPECT_THROW(OptimisePoseGraph(poses, {}, edges), std::invalid_argument);
  edges = l.edges;
  edges[3].b = edges[3].a;
  EXPECT_THROW(OptimisePoseGraph(poses, {}, edges), std::invalid_argument);
  edges = l.edges;
  edges[2].information(1, 1) = -1;
  EXPECT_THROW(OptimisePoseGraph(poses, {}, edges), std::invalid_argument);
  EXPECT_THROW(OptimisePoseGraph(poses, std::vector<bool>(3, false), l.edges), std::invalid_argument);
  PoseGraphOptions bad;
  bad.huber = -1;
  EXPECT_THROW(OptimisePoseGraph(poses, {}, l.edges, bad), OptionsError);
}

}  // namespace
}  // namespace vitrine::slam
