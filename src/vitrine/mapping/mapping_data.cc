#include "vitrine/mapping/mapping_data.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <sstream>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/trajectory_io.h"

namespace vitrine::mapping {
namespace {

double Deg(double d) { return d * std::numbers::pi / 180.0; }

// Camera (x right, y down, z forward) looking along floor +Y, pitched down, rolled.
Eigen::Isometry3d CameraPose(double height, double pitch_deg, double roll_deg) {
  Eigen::Matrix3d base;  // columns: camera axes in floor coordinates, level camera
  base.col(0) = Eigen::Vector3d::UnitX();
  base.col(1) = -Eigen::Vector3d::UnitZ();
  base.col(2) = Eigen::Vector3d::UnitY();
  const Eigen::Matrix3d pitch = Eigen::AngleAxisd(-Deg(pitch_deg), Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d roll = Eigen::AngleAxisd(Deg(roll_deg), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = pitch * base * roll;
  t.translation() = Eigen::Vector3d(0, 0, height);
  return t;
}

struct FrameEntry {
  double t;
  std::string file;
};

std::vector<FrameEntry> ReadFrameList(const fs::path& path) {
  std::istringstream in(ReadFile(path));
  std::string line;
  std::vector<FrameEntry> out;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    FrameEntry e;
    if (!(ls >> e.t >> e.file)) throw InputError(path.string(), fmt::format("line {}: expected 'timestamp filename'", number));
    out.push_back(e);
  }
  if (out.empty()) throw InputError(path.string(), "no frames listed");
  return out;
}

// Ground-truth pose at t (core's interpolation), 50 ms tolerance as TUM's tools use.
bool InterpolatePose(const Trajectory& traj, double t, Eigen::Isometry3d& pose) {
  const auto p = PoseAt(traj, t, 0.05);
  if (p) pose = *p;
  return p.has_value();
}

}  // namespace

void SyntheticFloorOptions::Check() const {
  ProblemList p("synthetic floor options");
  p.Require(width > 0 && height > 0 && fx > 0 && fy > 0, "image size and focal lengths must be > 0");
  p.Require(std::isfinite(camera_height) && camera_height > 0, "--camera-height must be > 0");
  p.Require(pitch_deg > 5 && pitch_deg <= 90, "--pitch must be in (5, 90] degrees so that the floor is visible");
  p.Require(std::isfinite(max_range) && max_range > 0, "--max-range must be > 0");
  p.Require(num_points >= 1 && num_points <= 10'000'000, fmt::format("--points must be in [1, 10^7], got {}", num_points));
  p.Require(std::isfinite(noise_px) && noise_px >= 0, "--noise-px must be >= 0");
  p.Require(std::isfinite(outlier_px) && outlier_px >= 0, "--outlier-px must be >= 0");
  p.Require(outlier_fraction >= 0 && outlier_fraction < 0.5, "--outliers must be in [0, 0.5)");
  p.ThrowIfAny();
}

SyntheticFloor GenerateSyntheticFloor(const SyntheticFloorOptions& o) {
  o.Check();
  SyntheticFloor out;
  out.camera = {o.fx, o.fy, o.width / 2.0, o.height / 2.0, o.width, o.height};
  out.floor_from_camera = CameraPose(o.camera_height, o.pitch_deg, o.roll_deg);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uu(0, o.width), uv(0, o.height), unit(0, 1), out_d(-o.outlier_px, o.outlier_px);
  std::normal_distribution<double> noise(0, o.noise_px);
  const Eigen::Vector3d c = out.floor_from_camera.translation();
  int attempts = 0;
  while (static_cast<int>(out.data.size()) < o.num_points) {
    if (++attempts > 1000 * o.num_points) throw OptionsError("synthetic floor: the floor is not visible within max_range (raise pitch or max_range)");
    const Eigen::Vector2d px(uu(rng), uv(rng));
    const Eigen::Vector3d ray = out.floor_from_camera.linear() * out.camera.Backproject(px.x(), px.y(), 1.0);
    if (ray.z() >= -1e-9) continue;  // at or above the horizon
    const double s = -c.z() / ray.z();
    const Eigen::Vector3d p = c + s * ray;
    if ((p - c).head<2>().norm() > o.max_range) continue;
    Correspondence exact{px, p.head<2>()};
    Correspondence noisy = exact;
    if (unit(rng) < o.outlier_fraction) {
      noisy.image += Eigen::Vector2d(out_d(rng), out_d(rng));
    } else {
      noisy.image += Eigen::Vector2d(noise(rng), noise(rng));
    }
    out.noiseless.push_back(exact);
    out.data.push_back(noisy);
  }
  return out;
}

void RgbdPlaneOptions::Check() const {
  ProblemList p("RGB-D plane options");
  p.Require(max_points >= 10, fmt::format("--points must be >= 10, got {}", max_points));
  p.Require(max_depth > 0, "--max-depth must be > 0");
  p.Require(std::isfinite(ransac_threshold) && ransac_threshold > 0, "--plane-threshold must be > 0");
  p.Require(ransac_iterations >= 1, "RANSAC iterations must be >= 1");
  p.Require(max_tilt_deg > 0 && max_tilt_deg <= 90, "--max-tilt must be in (0, 90]");
  p.ThrowIfAny();
}

RgbdPlaneResult ExtractRgbdPlaneCorrespondences(const fs::path& dir, const RgbdPlaneOptions& o) {
  o.Check();
  const fs::path meta_path = dir / "meta.json";
  nlohmann::json meta;
  try {
    meta = nlohmann::json::parse(ReadFile(meta_path));
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for numbers like 1e309
    throw InputError(meta_path.string(), fmt::format("not valid JSON ({})", e.what()));
  }
  PinholeCamera cam;
  double depth_scale = kTumDepthScale;
  try {
    const auto& c = meta.at("calibration");
    cam = {c.at("fx").get<double>(), c.at("fy").get<double>(), c.at("cx").get<double>(), c.at("cy").get<double>(), c.value("width", 640), c.value("height", 480)};
    depth_scale = c.value("depth_scale", kTumDepthScale);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(meta_path.string(), fmt::format("needs calibration.fx/fy/cx/cy ({})", e.what()));
  }
  const auto rgb = ReadFrameList(dir / "rgb.txt");
  const auto depth = ReadFrameList(dir / "depth.txt");
  const Trajectory gt = ReadTumTrajectory(dir / "groundtruth.txt");

  RgbdPlaneResult r;
  Eigen::Isometry3d pose;
  const FrameEntry* depth_frame = nullptr;
  auto nearest_depth = [&](double t) -> const FrameEntry* {
    const FrameEntry* best = nullptr;
    for (const auto& d : depth) {
      if (!best || std::abs(d.t - t) < std::abs(best->t - t)) best = &d;
    }
    return best && std::abs(best->t - t) < 0.02 ? best : nullptr;
  };
  int index = o.frame;
  if (index < 0) {
    for (std::size_t i = 0; i < rgb.size() && index < 0; ++i) {
      const FrameEntry* d = nearest_depth(rgb[i].t);
      if (d && fs::exists(dir / d->file) && fs::exists(dir / rgb[i].file) && InterpolatePose(gt, rgb[i].t, pose)) index = static_cast<int>(i);
    }
    if (index < 0) throw InputError(dir.string(), "no frame has depth on disk and ground truth");
  }
  if (index >= static_cast<int>(rgb.size())) throw InputError((dir / "rgb.txt").string(), fmt::format("frame {} out of range ({} frames)", index, rgb.size()));
  const FrameEntry& frame = rgb[index];
  depth_frame = nearest_depth(frame.t);
  if (!depth_frame) throw InputError((dir / "depth.txt").string(), fmt::format("no depth frame within 20 ms of rgb frame {}", index));
  if (!InterpolatePose(gt, frame.t, pose)) throw InputError((dir / "groundtruth.txt").string(), fmt::format("no ground-truth pose at t = {:.6f}", frame.t));
  r.rgb_file = frame.file;
  r.depth_file = depth_frame->file;
  r.timestamp = frame.t;
  const cv::Mat d = ReadDepthPng(dir / depth_frame->file, depth_scale);

  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> pixels;
  for (int v = 0; v < d.rows; ++v) {
    for (int u = 0; u < d.cols; ++u) {
      const float z = d.at<float>(v, u);
      if (!(z > 0) || !std::isfinite(z) || z > o.max_depth) continue;
      world.push_back(pose * cam.Backproject(u, v, z));
      pixels.emplace_back(u, v);
    }
  }
  r.valid_pixels = static_cast<int>(world.size());
  if (world.size() < 100) throw InputError(depth_frame->file, "too few valid depth pixels");

  // RANSAC: the near-horizontal plane with most inliers.
  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<std::size_t> pick(0, world.size() - 1);
  const double cos_tilt = std::cos(Deg(o.max_tilt_deg));
  int best_count = 0;
  Eigen::Vector3d best_n = Eigen::Vector3d::UnitZ();
  double best_d = 0;
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const Eigen::Vector3d& a = world[pick(rng)];
    const Eigen::Vector3d& b = world[pick(rng)];
    const Eigen::Vector3d& c = world[pick(rng)];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-9) continue;
    n.normalize();
    if (std::abs(n.z()) < cos_tilt) continue;
    if (n.z() < 0) n = -n;
    const double dd = -n.dot(a);
    int count = 0;
    for (std::size_t i = 0; i < world.size(); i += 4) count += std::abs(n.dot(world[i]) + dd) < o.ransac_threshold;
    if (count > best_count) {
      best_count = count;
      best_n = n;
      best_d = dd;
    }
  }
  if (best_count == 0) throw InputError(depth_frame->file, fmt::format("no plane within {} deg of horizontal", o.max_tilt_deg));
  // Least-squares refinement on the inliers (twice: the inlier set moves a little).
  std::vector<int> inliers;
  Eigen::Vector3d centroid;
  for (int pass = 0; pass < 2; ++pass) {
    inliers.clear();
    for (std::size_t i = 0; i < world.size(); ++i) {
      if (std::abs(best_n.dot(world[i]) + best_d) < o.ransac_threshold) inliers.push_back(static_cast<int>(i));
    }
    centroid.setZero();
    for (int i : inliers) centroid += world[i];
    centroid /= static_cast<double>(inliers.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int i : inliers) cov += (world[i] - centroid) * (world[i] - centroid).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    best_n = es.eigenvectors().col(0);
    if (best_n.z() < 0) best_n = -best_n;
    best_d = -best_n.dot(centroid);
  }
  double ss = 0;
  for (int i : inliers) ss += std::pow(best_n.dot(world[i]) + best_d, 2);
  r.inliers = static_cast<int>(inliers.size());
  r.rms_distance = std::sqrt(ss / std::max<std::size_t>(1, inliers.size()));
  r.normal = best_n;
  r.height = centroid.z();
  // Plane frame: X = world X projected onto the plane, Y = normal x X.
  Eigen::Vector3d ex = Eigen::Vector3d::UnitX() - best_n * best_n.x();
  if (ex.norm() < 1e-6) ex = Eigen::Vector3d::UnitY() - best_n * best_n.y();
  ex.normalize();
  const Eigen::Vector3d ey = best_n.cross(ex);
  // Seeded subsample without replacement (partial Fisher-Yates).
  std::vector<int> chosen = inliers;
  const std::size_t k = std::min<std::size_t>(chosen.size(), static_cast<std::size_t>(o.max_points));
  for (std::size_t i = 0; i < k; ++i) std::swap(chosen[i], chosen[i + rng() % (chosen.size() - i)]);
  chosen.resize(k);
  std::sort(chosen.begin(), chosen.end());
  for (int i : chosen) {
    const Eigen::Vector3d q = world[i] - centroid;
    r.data.push_back({pixels[i], Eigen::Vector2d(q.dot(ex), q.dot(ey))});
  }
  spdlog::debug("plane at z = {:.3f} m, normal ({:.3f} {:.3f} {:.3f}), {} of {} pixels, rms {:.4f} m", r.height, best_n.x(), best_n.y(), best_n.z(), r.inliers,
                r.valid_pixels, r.rms_distance);
  return r;
}

}  // namespace vitrine::mapping
