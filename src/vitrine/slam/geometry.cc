#include "vitrine/slam/geometry.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <stdexcept>
#include <string>

#include "vitrine/core/error.h"

namespace vitrine::slam {
namespace {

constexpr double kPi = 3.14159265358979323846;

void RequireCamera(const PinholeCamera& camera, const char* what) {
  if (!(camera.fx > 0 && camera.fy > 0 && std::isfinite(camera.cx) && std::isfinite(camera.cy)))
    throw std::invalid_argument(std::string(what) + ": the camera's focal lengths must be positive");
}

// SplitMix64: a fixed, portable generator (std::shuffle's use of the engine is not specified).
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  std::uint64_t Next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }

 private:
  std::uint64_t state_;
};

// order[k] = the input index visited k-th (Fisher-Yates with SplitMix64).
std::vector<int> SeededOrder(int n, std::uint64_t seed) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  SplitMix64 rng(seed);
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[static_cast<int>(rng.Next() % (i + 1))]);
  return order;
}

// Sets cv::theRNG() (thread-local) from the seed for a scope, then restores it.
class ScopedCvRng {
 public:
  explicit ScopedCvRng(std::uint64_t seed) : saved_(cv::theRNG().state) { cv::theRNG() = cv::RNG(seed); }
  ~ScopedCvRng() { cv::theRNG().state = saved_; }
  ScopedCvRng(const ScopedCvRng&) = delete;
  ScopedCvRng& operator=(const ScopedCvRng&) = delete;

 private:
  std::uint64_t saved_;
};

Eigen::Isometry3d FromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d r;
  cv::cv2eigen(R, r);
  Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::Quaterniond(r).normalized().toRotationMatrix();
  pose.translation() = t;
  return pose;
}

// Indices (into the seeded order) whose reprojection lies within `max_px` and in front.
std::vector<int> ReprojectionInliers(const Eigen::Isometry3d& camera_from_world,
                                     const std::vector<Eigen::Vector3d>& world, const std::vector<Eigen::Vector2d>& px,
                                     const std::vector<int>& order, const PinholeCamera& camera, double max_px) {
  std::vector<int> inliers;
  const double max2 = max_px * max_px;
  for (int k = 0; k < static_cast<int>(order.size()); ++k) {
    const Eigen::Vector3d pc = camera_from_world * world[order[k]];
    if (!(pc.z() > 0)) continue;
    if ((camera.Project(pc) - px[order[k]]).squaredNorm() <= max2) inliers.push_back(k);
  }
  return inliers;
}

}  // namespace

void PnpOptions::Check() const {
  ProblemList p("PnP options");
  p.Require(max_reprojection_px > 0, "max_reprojection_px must be > 0");
  p.Require(iterations >= 1, "iterations must be >= 1");
  p.Require(confidence > 0 && confidence < 1, "confidence must be in (0, 1)");
  p.Require(min_inliers >= 4, "min_inliers must be >= 4");
  p.ThrowIfAny();
}

void RelativePoseOptions::Check() const {
  ProblemList p("relative pose options");
  p.Require(max_epipolar_px > 0, "max_epipolar_px must be > 0");
  p.Require(confidence > 0 && confidence < 1, "confidence must be in (0, 1)");
  p.Require(min_inliers >= 5, "min_inliers must be >= 5");
  p.Require(min_parallax_deg >= 0, "min_parallax_deg must be >= 0");
  p.ThrowIfAny();
}

std::optional<PnpResult> SolvePnpRansac(const std::vector<Eigen::Vector3d>& world_points,
                                        const std::vector<Eigen::Vector2d>& pixels, const PinholeCamera& camera,
                                        const PnpOptions& options) {
  options.Check();
  if (world_points.size() != pixels.size())
    throw std::invalid_argument("SolvePnpRansac: " + std::to_string(world_points.size()) + " world points but " +
                                std::to_string(pixels.size()) + " pixels");
  RequireCamera(camera, "SolvePnpRansac");
  const int n = static_cast<int>(world_points.size());
  if (n < options.min_inliers) return std::nullopt;

  const std::vector<int> order = SeededOrder(n, options.seed);
  std::vector<cv::Point3d> object(n);
  std::vector<cv::Point2d> image(n);
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d& w = world_points[order[k]];
    const Eigen::Vector2d& p = pixels[order[k]];
    object[k] = {w.x(), w.y(), w.z()};
    image[k] = {p.x(), p.y()};
  }
  const cv::Mat K(camera.K());
  cv::Mat rvec, tvec;
  std::vector<int> ransac_inliers;
  try {
    // AP3P on minimal 4-point sets; OpenCV re-fits EPnP on the RANSAC inliers.
    const ScopedCvRng rng(options.seed);
    if (!cv::solvePnPRansac(object, image, K, cv::noArray(), rvec, tvec, false, options.iterations,
                            static_cast<float>(options.max_reprojection_px), options.confidence, ransac_inliers,
                            cv::SOLVEPNP_AP3P))
      return std::nullopt;
  } catch (const cv::Exception&) {
    return std::nullopt;  // degenerate configuration (e.g. all points on a line)
  }
  if (rvec.empty() || tvec.empty()) return std::nullopt;
  rvec.convertTo(rvec, CV_64F);
  tvec.convertTo(tvec, CV_64F);

  // Re-classify with the RANSAC pose, then Levenberg-Marquardt on the inliers until the set is stable.
  Eigen::Isometry3d pose = FromRvecTvec(rvec, tvec);
  std::vector<int> inliers =
      ReprojectionInliers(pose, world_points, pixels, order, camera, options.max_reprojection_px);
  for (int round = 0; round < 3; ++round) {
    if (static_cast<int>(inliers.size()) < std::max(options.min_inliers, 4)) return std::nullopt;
    std::vector<cv::Point3d> obj_in;
    std::vector<cv::Point2d> img_in;
    obj_in.reserve(inliers.size());
    img_in.reserve(inliers.size());
    for (int k : inliers) {
      obj_in.push_back(object[k]);
      img_in.push_back(image[k]);
    }
    cv::solvePnPRefineLM(obj_in, img_in, K, cv::noArray(), rvec, tvec,
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 1e-12));
    pose = FromRvecTvec(rvec, tvec);
    std::vector<int> next = ReprojectionInliers(pose, world_points, pixels, order, camera, options.max_reprojection_px);
    const bool stable = next == inliers;
    inliers = std::move(next);
    if (stable) break;
  }
  if (static_cast<int>(inliers.size()) < options.min_inliers) return std::nullopt;
  if (!pose.matrix().allFinite()) return std::nullopt;

  PnpResult result;
  result.camera_from_world = pose;
  result.inliers.reserve(inliers.size());
  for (int k : inliers) result.inliers.push_back(order[k]);
  std::sort(result.inliers.begin(), result.inliers.end());
  return result;
}

std::optional<Eigen::Vector3d> TriangulatePoint(const std::vector<Eigen::Isometry3d>& camera_from_world,
                                                const std::vector<Eigen::Vector2d>& pixels, const PinholeCamera& camera,
                                                double min_parallax_deg) {
  if (camera_from_world.size() != pixels.size())
    throw std::invalid_argument("TriangulatePoint: " + std::to_string(camera_from_world.size()) + " poses but " +
                                std::to_string(pixels.size()) + " pixels");
  if (!(min_parallax_deg >= 0)) throw std::invalid_argument("TriangulatePoint: min_parallax_deg must be >= 0");
  RequireCamera(camera, "TriangulatePoint");
  const int n = static_cast<int>(pixels.size());
  if (n < 2) return std::nullopt;

  // Parallax: the widest angle between two viewing rays (world frame).
  std::vector<Eigen::Vector3d> rays(n);
  std::vector<Eigen::Vector2d> normalised(n);
  for (int i = 0; i < n; ++i) {
    normalised[i] = {(pixels[i].x() - camera.cx) / camera.fx, (pixels[i].y() - camera.cy) / camera.fy};
    rays[i] = camera_from_world[i].linear().transpose() *
              Eigen::Vector3d(normalised[i].x(), normalised[i].y(), 1).normalized();
  }
  double min_cos = 1;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) min_cos = std::min(min_cos, rays[i].dot(rays[j]));
  const double parallax_deg = std::acos(std::clamp(min_cos, -1.0, 1.0)) * 180 / kPi;
  if (!(parallax_deg >= min_parallax_deg) || parallax_deg <= 0) return std::nullopt;

  // DLT on normalised coordinates, each row scaled to unit length.
  Eigen::MatrixXd A(2 * n, 4);
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix<double, 3, 4> P;
    P.leftCols<3>() = camera_from_world[i].linear();
    P.col(3) = camera_from_world[i].translation();
    A.row(2 * i) = normalised[i].x() * P.row(2) - P.row(0);
    A.row(2 * i + 1) = normalised[i].y() * P.row(2) - P.row(1);
    A.row(2 * i).normalize();
    A.row(2 * i + 1).normalize();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (!(std::abs(h(3)) > 1e-12 * h.head<3>().norm())) return std::nullopt;  // at infinity
  Eigen::Vector3d X = h.head<3>() / h(3);

  // Gauss-Newton on the pixel reprojection error.
  auto cost = [&](const Eigen::Vector3d& x) {
    double c = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d pc = camera_from_world[i] * x;
      if (!(pc.z() > 0)) return std::numeric_limits<double>::infinity();
      c += (camera.Project(pc) - pixels[i]).squaredNorm();
    }
    return c;
  };
  double current = cost(X);
  for (int it = 0; it < 5 && std::isfinite(current) && current > 0; ++it) {
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      const Eigen::Matrix3d& R = camera_from_world[i].linear();
      const Eigen::Vector3d pc = camera_from_world[i] * X;
      const double iz = 1 / pc.z();
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << camera.fx * iz, 0, -camera.fx * pc.x() * iz * iz, 0, camera.fy * iz, -camera.fy * pc.y() * iz * iz;
      const Eigen::Matrix<double, 2, 3> J = dproj * R;
      const Eigen::Vector2d r = camera.Project(pc) - pixels[i];
      H += J.transpose() * J;
      g += J.transpose() * r;
    }
    const Eigen::Vector3d step = -H.ldlt().solve(g);
    if (!step.allFinite()) break;
    const Eigen::Vector3d candidate = X + step;
    const double next = cost(candidate);
    if (!(next < current)) break;
    X = candidate;
    const bool small = step.norm() <= 1e-14 * (1 + X.norm());
    current = next;
    if (small) break;
  }

  if (!X.allFinite()) return std::nullopt;
  for (int i = 0; i < n; ++i)
    if (!((camera_from_world[i] * X).z() > 0)) return std::nullopt;  // cheirality
  return X;
}

std::optional<RelativePose> EstimateRelativePose(const std::vector<Eigen::Vector2d>& first,
                                                 const std::vector<Eigen::Vector2d>& second,
                                                 const PinholeCamera& camera, const RelativePoseOptions& options) {
  options.Check();
  if (first.size() != second.size())
    throw std::invalid_argument("EstimateRelativePose: " + std::to_string(first.size()) + " and " +
                                std::to_string(second.size()) + " pixels");
  RequireCamera(camera, "EstimateRelativePose");
  const int n = static_cast<int>(first.size());
  if (n < options.min_inliers) return std::nullopt;

  const std::vector<int> order = SeededOrder(n, options.seed);
  std::vector<cv::Point2d> p1(n), p2(n);
  for (int k = 0; k < n; ++k) {
    p1[k] = {first[order[k]].x(), first[order[k]].y()};
    p2[k] = {second[order[k]].x(), second[order[k]].y()};
  }
  const cv::Mat K(camera.K());
  cv::Mat mask, R, t, triangulated;
  int good = 0;
  try {
    const ScopedCvRng rng(options.seed);
    cv::Mat E = cv::findEssentialMat(p1, p2, K, cv::RANSAC, options.confidence, options.max_epipolar_px, 1000, mask);
    if (E.rows < 3 || E.cols != 3) return std::nullopt;
    E = E.rowRange(0, 3).clone();  // with exactly five points several solutions are stacked
    // Points farther than 50 baselines fail the cheirality test (as cv::recoverPose's default).
    good = cv::recoverPose(E, p1, p2, K, R, t, 50.0, mask, triangulated);
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  if (good < options.min_inliers || mask.empty()) return std::nullopt;

  Eigen::Matrix3d r;
  cv::cv2eigen(R, r);
  Eigen::Vector3d tr(t.at<double>(0), t.at<double>(1), t.at<double>(2));
  if (!(tr.norm() > 0) || !r.allFinite()) return std::nullopt;
  tr.normalize();
  const Eigen::Vector3d centre2 = -r.transpose() * tr;  // second camera centre in the first frame

  RelativePose result;
  result.second_from_first.linear() = Eigen::Quaterniond(r).normalized().toRotationMatrix();
  result.second_from_first.translation() = tr;
  std::vector<double> parallax;
  triangulated.convertTo(triangulated, CV_64F);
  for (int k = 0; k < n; ++k) {
    if (!mask.at<unsigned char>(k)) continue;
    result.inliers.push_back(order[k]);
    const double w = triangulated.at<double>(3, k);
    const Eigen::Vector3d X(triangulated.at<double>(0, k) / w, triangulated.at<double>(1, k) / w,
                            triangulated.at<double>(2, k) / w);
    const double c = X.normalized().dot((X - centre2).normalized());
    parallax.push_back(std::isfinite(c) ? std::acos(std::clamp(c, -1.0, 1.0)) * 180 / kPi : 0.0);
  }
  if (static_cast<int>(result.inliers.size()) < options.min_inliers) return std::nullopt;
  std::nth_element(parallax.begin(), parallax.begin() + parallax.size() / 2, parallax.end());
  const double median = parallax[parallax.size() / 2];
  if (!(median >= options.min_parallax_deg)) return std::nullopt;
  std::sort(result.inliers.begin(), result.inliers.end());
  return result;
}

std::vector<Eigen::Vector2d> UndistortPixels(const std::vector<Eigen::Vector2d>& pixels, const PinholeCamera& camera,
                                             const std::vector<double>& distortion) {
  if (distortion.empty() || pixels.empty()) return pixels;
  const std::size_t d = distortion.size();
  if (d != 4 && d != 5 && d != 8 && d != 12 && d != 14)
    throw std::invalid_argument("UndistortPixels: " + std::to_string(d) +
                                " distortion coefficients (expected 4, 5, 8, 12 or 14)");
  RequireCamera(camera, "UndistortPixels");
  std::vector<cv::Point2d> src(pixels.size()), dst;
  for (std::size_t i = 0; i < pixels.size(); ++i) src[i] = {pixels[i].x(), pixels[i].y()};
  const cv::Mat K(camera.K());
  cv::undistortPoints(src, dst, K, distortion, cv::noArray(), K,
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-12));
  std::vector<Eigen::Vector2d> out(dst.size());
  for (std::size_t i = 0; i < dst.size(); ++i) out[i] = {dst[i].x, dst[i].y};
  return out;
}

}  // namespace vitrine::slam
