#include "vitrine/eval/trajectory_metrics.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine::eval {
namespace {

Eigen::Matrix4d RigidInverse(const Eigen::Matrix4d& m) {
  Eigen::Matrix4d inv = Eigen::Matrix4d::Identity();
  inv.topLeftCorner<3, 3>() = m.topLeftCorner<3, 3>().transpose();
  inv.topRightCorner<3, 1>() = -inv.topLeftCorner<3, 3>() * m.topRightCorner<3, 1>();
  return inv;
}

// |a - b| the way numpy computes `np.abs(stamps - stamp)`: one subtraction, then abs.
double AbsDiff(double a, double b) { return std::abs(a - b); }

// Index of the element of the sorted `values` nearest `x` by |values[k] - x|, the first one on a
// tie (numpy's argmin), searching only in [begin, values.size()).
std::size_t NearestIndex(const std::vector<double>& values, std::size_t begin, double x) {
  const auto it = std::lower_bound(values.begin() + static_cast<std::ptrdiff_t>(begin), values.end(), x);
  std::size_t k = static_cast<std::size_t>(it - values.begin());
  if (k == values.size()) k = values.size() - 1;
  if (k > begin && AbsDiff(values[k - 1], x) <= AbsDiff(values[k], x)) --k;
  // Equal values (a pose that did not move, rounding of shifted stamps): argmin takes the first.
  while (k > begin && AbsDiff(values[k - 1], x) == AbsDiff(values[k], x)) --k;
  return k;
}

std::string Trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

bool IsDataLine(const std::string& line) {
  const std::string t = Trim(line);
  return !t.empty() && t[0] != '#';
}

}  // namespace

TrajectoryAlignment ParseTrajectoryAlignment(const std::string& name) {
  if (name == "none") return TrajectoryAlignment::kNone;
  if (name == "se3") return TrajectoryAlignment::kSe3;
  if (name == "sim3") return TrajectoryAlignment::kSim3;
  if (name == "origin") return TrajectoryAlignment::kOrigin;
  throw OptionsError(fmt::format("--align: '{}' is not one of se3, sim3, origin, none", name));
}

std::string TrajectoryAlignmentName(TrajectoryAlignment a) {
  switch (a) {
    case TrajectoryAlignment::kNone: return "none";
    case TrajectoryAlignment::kSe3: return "se3";
    case TrajectoryAlignment::kSim3: return "sim3";
    case TrajectoryAlignment::kOrigin: return "origin";
  }
  return "?";
}

RpeUnit ParseRpeUnit(const std::string& name) {
  if (name == "frames") return RpeUnit::kFrames;
  if (name == "m") return RpeUnit::kMetres;
  throw OptionsError(fmt::format("--rpe-unit: '{}' is not one of frames, m", name));
}

std::string RpeUnitName(RpeUnit u) { return u == RpeUnit::kFrames ? "frames" : "m"; }

void TrajectoryEvalOptions::Check() const {
  ProblemList p("eval traj");
  p.Require(std::isfinite(max_dt) && max_dt >= 0, fmt::format("--max-dt must be a finite number >= 0 s, got {}", max_dt));
  p.Require(std::isfinite(offset), fmt::format("--offset must be a finite number of seconds, got {}", offset));
  p.Require(std::isfinite(rpe_delta) && rpe_delta > 0, fmt::format("--rpe-delta must be > 0, got {}", rpe_delta));
  if (rpe_unit == RpeUnit::kFrames && std::isfinite(rpe_delta)) {
    p.Require(rpe_delta == std::floor(rpe_delta) && rpe_delta <= 1e9,
              fmt::format("--rpe-delta must be a whole number of frames with --rpe-unit frames, got {}", rpe_delta));
  }
  p.Require(std::isfinite(rpe_rel_tol) && rpe_rel_tol >= 0, "the all-pairs path tolerance must be >= 0");
  p.ThrowIfAny();
}

ErrorStats ComputeErrorStats(const std::vector<double>& errors) {
  if (errors.empty()) throw Error("ComputeErrorStats: no errors");
  ErrorStats s;
  s.count = errors.size();
  const double n = static_cast<double>(errors.size());
  double sum = 0;
  for (double e : errors) {
    sum += e;
    s.sse += e * e;
  }
  s.mean = sum / n;
  s.rmse = std::sqrt(s.sse / n);
  double var = 0;
  for (double e : errors) var += (e - s.mean) * (e - s.mean);
  s.std = std::sqrt(var / n);  // numpy's np.std: population standard deviation
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  s.min = sorted.front();
  s.max = sorted.back();
  const std::size_t m = sorted.size() / 2;
  s.median = sorted.size() % 2 ? sorted[m] : 0.5 * (sorted[m - 1] + sorted[m]);
  return s;
}

Association AssociateTrajectories(const std::vector<double>& first_stamps, const std::vector<double>& second_stamps,
                                  double max_diff, double offset) {
  Association a;
  if (first_stamps.empty() || second_stamps.empty()) return a;
  // evo walks the shorter trajectory and searches the longer one, shifted by +offset when the
  // longer one is the second (whose offset it is), by -offset when it is the first.
  const bool second_longer = second_stamps.size() > first_stamps.size();
  const std::vector<double>& shorter = second_longer ? first_stamps : second_stamps;
  const std::vector<double>& longer = second_longer ? second_stamps : first_stamps;
  const double shift = second_longer ? offset : -offset;
  std::vector<double> shifted(longer.size());
  for (std::size_t k = 0; k < longer.size(); ++k) shifted[k] = longer[k] + shift;
  for (std::size_t i = 0; i < shorter.size(); ++i) {
    const std::size_t j = NearestIndex(shifted, 0, shorter[i]);
    if (AbsDiff(shifted[j], shorter[i]) <= max_diff) {
      a.first.push_back(second_longer ? i : j);
      a.second.push_back(second_longer ? j : i);
    }
  }
  return a;
}

bool UmeyamaPossible(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to) {
  if (from.cols() != to.cols() || from.cols() < 2) return false;
  const Eigen::Vector3d mf = from.rowwise().mean(), mt = to.rowwise().mean();
  const Eigen::Matrix3d cov =
      (to.colwise() - mt) * (from.colwise() - mf).transpose() / static_cast<double>(from.cols());
  const Eigen::Vector3d d = Eigen::JacobiSVD<Eigen::Matrix3d>(cov).singularValues();
  int nonzero = 0;
  for (int k = 0; k < 3; ++k) nonzero += d[k] > std::numeric_limits<double>::epsilon();
  return nonzero >= 2;  // evo: "Degenerate covariance rank, Umeyama alignment is not possible"
}

Sim3 UmeyamaAlignment(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to, bool with_scale) {
  if (!UmeyamaPossible(from, to)) {
    throw Error("UmeyamaAlignment: degenerate point sets (fewer than 3 points, or all on one line)");
  }
  // Eigen's umeyama is Umeyama's closed form as evo's geometry.umeyama_alignment computes it
  // (cross-covariance / n, reflection fix from det(U) det(V), scale = trace(D S) / sigma_from^2).
  const Eigen::Matrix4d T = Eigen::umeyama(from, to, with_scale);
  Sim3 s;
  s.scale = with_scale ? T.block<3, 1>(0, 0).norm() : 1.0;
  s.rotation = T.topLeftCorner<3, 3>() / s.scale;
  s.translation = T.topRightCorner<3, 1>();
  return s;
}

std::vector<std::pair<std::size_t, std::size_t>> RpePairs(const std::vector<Eigen::Matrix4d>& poses, double delta,
                                                          RpeUnit unit, bool all_pairs, double rel_tol) {
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  const std::size_t n = poses.size();
  if (n == 0) return pairs;
  if (unit == RpeUnit::kFrames) {
    const auto d = static_cast<std::size_t>(delta);
    if (d == 0) return pairs;
    if (all_pairs) {
      for (std::size_t i = 0; i + d < n; ++i) pairs.emplace_back(i, i + d);
    } else {
      for (std::size_t i = 0; i + d < n; i += d) pairs.emplace_back(i, i + d);
    }
    return pairs;
  }
  if (all_pairs) {
    // Accumulated path from the first pose; for each i the j > i whose path from i is nearest delta.
    std::vector<double> distance(n, 0.0);
    for (std::size_t k = 1; k < n; ++k) {
      distance[k] = distance[k - 1] + (poses[k].topRightCorner<3, 1>() - poses[k - 1].topRightCorner<3, 1>()).norm();
    }
    const double tol = delta * rel_tol;
    for (std::size_t i = 0; i + 1 < n; ++i) {
      // distance[k] - distance[i] is monotone in k, so the nearest to delta sits beside lower_bound.
      auto value = [&](std::size_t k) { return distance[k] - distance[i]; };
      std::size_t lo = i + 1, hi = n;  // first k with value(k) >= delta
      while (lo < hi) {
        const std::size_t mid = lo + (hi - lo) / 2;
        if (value(mid) < delta) lo = mid + 1; else hi = mid;
      }
      std::size_t k = std::min(lo, n - 1);
      auto err = [&](std::size_t q) { return std::abs(value(q) - delta); };
      if (k > i + 1 && err(k - 1) <= err(k)) --k;
      while (k > i + 1 && err(k - 1) == err(k)) --k;
      if (err(k) > tol) continue;
      pairs.emplace_back(i, k);
    }
    return pairs;
  }
  // Consecutive: a pose is kept each time the path since the last kept one reaches delta (the first
  // pose is not kept unless delta is 0, as in evo), and consecutive kept poses are paired.
  std::vector<std::size_t> ids;
  double path = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (k > 0) path += (poses[k].topRightCorner<3, 1>() - poses[k - 1].topRightCorner<3, 1>()).norm();
    if (path >= delta) {
      ids.push_back(k);
      path = 0;
    }
  }
  for (std::size_t k = 0; k + 1 < ids.size(); ++k) pairs.emplace_back(ids[k], ids[k + 1]);
  return pairs;
}

TrajectoryEvalResult EvaluateTrajectory(const Trajectory& gt, const Trajectory& est, const TrajectoryEvalOptions& options,
                                        const std::string& gt_name, const std::string& est_name) {
  options.Check();
  if (gt.empty()) throw InputError(gt_name, "no poses");
  if (est.empty()) throw InputError(est_name, "no poses");
  TrajectoryEvalResult r;
  r.gt_name = gt_name;
  r.est_name = est_name;
  r.options = options;
  r.gt_poses = gt.size();
  r.est_poses = est.size();

  std::vector<double> gt_stamps, est_stamps;
  for (const auto& p : gt) gt_stamps.push_back(p.timestamp);
  for (const auto& p : est) est_stamps.push_back(p.timestamp);
  r.association = AssociateTrajectories(gt_stamps, est_stamps, options.max_dt, options.offset);
  const std::size_t n = r.association.size();
  if (n == 0) {
    throw InputError(est_name, fmt::format("no pose lies within --max-dt {} s of a pose of {} (--offset {} s): the "
                                           "estimate spans {:.6f} .. {:.6f} s, the ground truth {:.6f} .. {:.6f} s",
                                           options.max_dt, gt_name, options.offset, est_stamps.front(),
                                           est_stamps.back(), gt_stamps.front(), gt_stamps.back()));
  }

  Eigen::Matrix3Xd gt_xyz(3, static_cast<Eigen::Index>(n)), est_xyz(3, static_cast<Eigen::Index>(n));
  std::vector<Eigen::Matrix4d> est_poses(n);
  r.gt.resize(n);
  r.stamps.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const StampedPose& g = gt[r.association.first[k]];
    const StampedPose& e = est[r.association.second[k]];
    r.stamps[k] = g.timestamp;
    r.gt[k] = g.world_from_camera;
    est_poses[k] = e.world_from_camera.matrix();
    gt_xyz.col(static_cast<Eigen::Index>(k)) = g.world_from_camera.translation();
    est_xyz.col(static_cast<Eigen::Index>(k)) = e.world_from_camera.translation();
  }

  switch (options.align) {
    case TrajectoryAlignment::kNone: break;
    case TrajectoryAlignment::kSe3:
    case TrajectoryAlignment::kSim3:
      if (!UmeyamaPossible(est_xyz, gt_xyz)) {
        throw InputError(est_name,
                         fmt::format("{} associated pose pair(s) with {} are too few (or lie on one line) for "
                                     "--align {}: it needs 3 or more positions not on one line (use --align none or "
                                     "origin, or a larger --max-dt)",
                                     n, gt_name, TrajectoryAlignmentName(options.align)));
      }
      r.alignment = UmeyamaAlignment(est_xyz, gt_xyz, options.align == TrajectoryAlignment::kSim3);
      break;
    case TrajectoryAlignment::kOrigin: {
      // evo's --align_origin: the estimate's first pose is moved onto the ground truth's first pose.
      const Eigen::Matrix4d T = r.gt[0].matrix() * RigidInverse(est_poses[0]);
      r.alignment.rotation = T.topLeftCorner<3, 3>();
      r.alignment.translation = T.topRightCorner<3, 1>();
      break;
    }
  }
  // As evo: positions are scaled, then the rigid part is applied to the whole pose.
  r.est.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    Eigen::Matrix4d p = Eigen::Matrix4d::Identity();
    p.topLeftCorner<3, 3>() = r.alignment.rotation * est_poses[k].topLeftCorner<3, 3>();
    p.topRightCorner<3, 1>() = r.alignment.Apply(est_poses[k].topRightCorner<3, 1>());
    r.est[k] = p;
  }

  r.ate_errors.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    r.ate_errors[k] = (r.est[k].topRightCorner<3, 1>() - r.gt[k].translation()).norm();
    if (!std::isfinite(r.ate_errors[k])) {
      throw InputError(est_name, fmt::format("pose at {:.6f} s gives a non-finite error", r.stamps[k]));
    }
    if (k > 0) r.gt_path_length += (r.gt[k].translation() - r.gt[k - 1].translation()).norm();
  }
  r.ate = ComputeErrorStats(r.ate_errors);

  // RPE: pairs chosen on the (aligned) estimate, as evo's default (pairs_from_reference = False).
  r.rpe_pairs = RpePairs(r.est, options.rpe_delta, options.rpe_unit, options.rpe_all_pairs, options.rpe_rel_tol);
  if (r.rpe_pairs.empty()) {
    throw OptionsError(fmt::format("--rpe-delta {} {} gives no pose pair among the {} poses of {} associated with {}{}",
                                   options.rpe_delta, RpeUnitName(options.rpe_unit), n, est_name, gt_name,
                                   options.rpe_unit == RpeUnit::kMetres
                                       ? fmt::format(" (ground-truth path {:.3f} m)", r.gt_path_length)
                                       : std::string()));
  }
  for (const auto& [i, j] : r.rpe_pairs) {
    const Eigen::Matrix4d q_rel = RigidInverse(r.gt[i].matrix()) * r.gt[j].matrix();
    const Eigen::Matrix4d p_rel = RigidInverse(r.est[i]) * r.est[j];
    const Eigen::Matrix4d e = RigidInverse(q_rel) * p_rel;
    r.rpe_trans_errors.push_back(e.topRightCorner<3, 1>().norm());
    const Eigen::Matrix3d rot = e.topLeftCorner<3, 3>();
    const double c = std::clamp((rot.trace() - 1.0) / 2.0, -1.0, 1.0);
    // acos loses precision near 0; the quaternion route (AngleAxis) is accurate everywhere.
    const double angle = c > 0.999 ? Eigen::AngleAxisd(Eigen::Quaterniond(rot).normalized()).angle() : std::acos(c);
    r.rpe_rot_errors_deg.push_back(std::abs(angle) * 180.0 / M_PI);
  }
  r.rpe_trans = ComputeErrorStats(r.rpe_trans_errors);
  r.rpe_rot_deg = ComputeErrorStats(r.rpe_rot_errors_deg);
  return r;
}

// --- Reading ----------------------------------------------------------------------------------

std::string TrajectoryFormatName(TrajectoryFormat f) {
  switch (f) {
    case TrajectoryFormat::kTum: return "TUM";
    case TrajectoryFormat::kKitti: return "KITTI";
    case TrajectoryFormat::kEuroc: return "EuRoC csv";
  }
  return "?";
}

namespace {

TrajectoryFormat DetectFormat(const std::string& text, const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext == ".csv") return TrajectoryFormat::kEuroc;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!IsDataLine(line)) continue;
    std::istringstream ls(line);
    std::string token;
    int count = 0;
    while (ls >> token) ++count;
    if (count == 8) return TrajectoryFormat::kTum;
    if (count == 12) return TrajectoryFormat::kKitti;
    throw InputError(path.string(), fmt::format("line {}: {} values; a trajectory needs 8 a line (TUM: t tx ty tz qx "
                                                "qy qz qw) or 12 (KITTI: row-major 3x4 [R|t]), or a .csv name (EuRoC)",
                                                number, count));
  }
  throw InputError(path.string(), "no poses (the file is empty or holds only comments)");
}

}  // namespace

TrajectoryFormat DetectTrajectoryFormat(const fs::path& path) { return DetectFormat(ReadFile(path), path); }

Trajectory ParseEurocTrajectory(const std::string& text, const std::string& name) {
  Trajectory t;
  std::istringstream in(text);
  std::string line;
  int number = 0, previous_line = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!IsDataLine(line)) continue;
    std::vector<double> v;
    std::stringstream ls(line);
    std::string item;
    while (std::getline(ls, item, ',')) {
      const std::string s = Trim(item);
      std::size_t used = 0;
      double x = 0;
      try {
        x = std::stod(s, &used);
      } catch (...) {
        used = 0;
      }
      if (s.empty() || used != s.size()) {
        throw InputError(name, fmt::format("line {}: '{}' is not a number", number, s));
      }
      if (!std::isfinite(x)) throw InputError(name, fmt::format("line {}: non-finite value", number));
      v.push_back(x);
    }
    if (v.size() < 8) {
      throw InputError(name, fmt::format("line {}: expected at least 8 comma-separated values (t[ns], p xyz, q wxyz), "
                                         "found {}",
                                         number, v.size()));
    }
    const double stamp = v[0] / 1e9;  // as evo: the nanosecond count as a double, divided by 1e9
    if (!t.empty() && stamp < t.back().timestamp) {
      throw InputError(name, fmt::format("line {}: timestamp is before the previous one (line {}); poses must be "
                                         "sorted by time",
                                         number, previous_line));
    }
    previous_line = number;
    const Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
    if (std::abs(q.norm() - 1.0) > 1e-2) {
      throw InputError(name, fmt::format("line {}: quaternion is not unit length (|q| = {:.4f})", number, q.norm()));
    }
    StampedPose p;
    p.timestamp = stamp;
    p.world_from_camera.linear() = q.normalized().toRotationMatrix();
    p.world_from_camera.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    t.push_back(p);
  }
  if (t.empty()) throw InputError(name, "no poses (the file is empty or holds only comments)");
  return t;
}

std::vector<double> ReadTimestamps(const fs::path& path) {
  const std::string text = ReadFile(path);
  std::vector<double> stamps;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!IsDataLine(line)) continue;
    std::istringstream ls(line);
    double x = 0;
    std::string rest;
    if (!(ls >> x) || (ls >> rest)) {
      throw InputError(path.string(), fmt::format("line {}: expected one timestamp, found '{}'", number, Trim(line)));
    }
    if (!std::isfinite(x)) throw InputError(path.string(), fmt::format("line {}: non-finite timestamp", number));
    if (!stamps.empty() && x < stamps.back()) {
      throw InputError(path.string(), fmt::format("line {}: timestamp {} is before the previous one", number, x));
    }
    stamps.push_back(x);
  }
  if (stamps.empty()) throw InputError(path.string(), "no timestamps");
  return stamps;
}

LoadedTrajectory LoadTrajectory(const fs::path& path, const fs::path& times) {
  const std::string text = ReadFile(path);
  LoadedTrajectory out;
  out.format = DetectFormat(text, path);
  switch (out.format) {
    case TrajectoryFormat::kTum: out.poses = ParseTumTrajectory(text, path.string(), /*allow_repeated_timestamps=*/true); break;
    case TrajectoryFormat::kEuroc: out.poses = ParseEurocTrajectory(text, path.string()); break;
    case TrajectoryFormat::kKitti:
      out.poses = ParseKittiTrajectory(text, path.string());
      if (times.empty()) {
        out.index_stamps = true;
      } else {
        const std::vector<double> stamps = ReadTimestamps(times);
        if (stamps.size() != out.poses.size()) {
          throw InputError(times.string(), fmt::format("has {} timestamps but {} has {} poses", stamps.size(),
                                                       path.string(), out.poses.size()));
        }
        for (std::size_t k = 0; k < stamps.size(); ++k) out.poses[k].timestamp = stamps[k];
      }
      break;
  }
  return out;
}

}  // namespace vitrine::eval
