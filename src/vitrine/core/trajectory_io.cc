#include "vitrine/core/trajectory_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine {
namespace {

template <typename F>
void ForEachDataLine(const std::string& text, F&& f) {
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    f(line, number);
  }
}

std::vector<double> ParseNumbers(const std::string& line, std::size_t expected, const std::string& name, int number) {
  std::istringstream ls(line);
  std::vector<double> v;
  double x;
  while (ls >> x) v.push_back(x);
  if (!ls.eof() || v.size() != expected) {
    throw InputError(name, fmt::format("line {}: expected {} numbers, found '{}'", number, expected, line));
  }
  for (double value : v) {
    if (!std::isfinite(value)) throw InputError(name, fmt::format("line {}: non-finite value", number));
  }
  return v;
}

}  // namespace

Trajectory ReadTumTrajectory(const fs::path& path, bool allow_repeated_timestamps) {
  return ParseTumTrajectory(ReadFile(path), path.string(), allow_repeated_timestamps);
}

Trajectory ParseTumTrajectory(const std::string& text, const std::string& name, bool allow_repeated_timestamps) {
  Trajectory t;
  int previous_line = 0;
  ForEachDataLine(text, [&](const std::string& line, int number) {
    const auto v = ParseNumbers(line, 8, name, number);
    if (!t.empty() && !(v[0] > t.back().timestamp || (allow_repeated_timestamps && v[0] == t.back().timestamp))) {
      throw InputError(name, fmt::format("line {}: timestamp {:.6f} is {} the previous one ({:.6f} on line {}); "
                                         "poses must be sorted by time{}",
                                         number, v[0], allow_repeated_timestamps ? "before" : "not after",
                                         t.back().timestamp, previous_line,
                                         allow_repeated_timestamps ? "" : ", without repeats"));
    }
    previous_line = number;
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1.0) > 1e-2) {
      throw InputError(name, fmt::format("line {}: quaternion is not unit length (|q| = {:.4f})", number, q.norm()));
    }
    StampedPose p;
    p.timestamp = v[0];
    p.world_from_camera.linear() = q.normalized().toRotationMatrix();
    p.world_from_camera.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    t.push_back(p);
  });
  if (t.empty()) throw InputError(name, "no poses (the file is empty or holds only comments)");
  return t;
}

void WriteTumTrajectory(const fs::path& path, const Trajectory& trajectory) {
  std::string out = "# timestamp tx ty tz qx qy qz qw\n";
  for (const auto& p : trajectory) {
    const Eigen::Quaterniond q(p.world_from_camera.linear());
    const Eigen::Vector3d t = p.world_from_camera.translation();
    out += fmt::format("{:.6f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f}\n", p.timestamp, t.x(), t.y(), t.z(), q.x(),
                       q.y(), q.z(), q.w());
  }
  WriteFileAtomically(path, out);
}

Trajectory ReadKittiTrajectory(const fs::path& path) { return ParseKittiTrajectory(ReadFile(path), path.string()); }

Trajectory ParseKittiTrajectory(const std::string& text, const std::string& name) {
  Trajectory t;
  ForEachDataLine(text, [&](const std::string& line, int number) {
    const auto v = ParseNumbers(line, 12, name, number);
    StampedPose p;
    p.timestamp = static_cast<double>(t.size());
    Eigen::Matrix3d R;
    R << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3) {
      throw InputError(name, fmt::format("line {}: rotation part is not orthonormal", number));
    }
    p.world_from_camera.linear() = R;
    p.world_from_camera.translation() = Eigen::Vector3d(v[3], v[7], v[11]);
    t.push_back(p);
  });
  if (t.empty()) throw InputError(name, "no poses (the file is empty or holds only comments)");
  return t;
}

void WriteKittiTrajectory(const fs::path& path, const Trajectory& trajectory) {
  std::string out;
  for (const auto& p : trajectory) {
    const Eigen::Matrix<double, 3, 4> m = p.world_from_camera.matrix().topRows<3>();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) out += fmt::format("{}{:.9e}", (r == 0 && c == 0) ? "" : " ", m(r, c));
    }
    out += "\n";
  }
  WriteFileAtomically(path, out);
}

std::optional<Eigen::Isometry3d> PoseAt(const Trajectory& trajectory, double t, double max_gap) {
  if (trajectory.empty()) return std::nullopt;
  auto it = std::lower_bound(trajectory.begin(), trajectory.end(), t,
                             [](const StampedPose& p, double time) { return p.timestamp < time; });
  if (it == trajectory.begin() || it == trajectory.end()) {
    const StampedPose& nearest = it == trajectory.end() ? trajectory.back() : trajectory.front();
    if (std::abs(nearest.timestamp - t) > max_gap) return std::nullopt;
    return nearest.world_from_camera;
  }
  const StampedPose& b = *it;
  const StampedPose& a = *(it - 1);
  const double span = b.timestamp - a.timestamp;
  if (span > 2 * max_gap && std::min(t - a.timestamp, b.timestamp - t) > max_gap) return std::nullopt;
  const double w = span > 0 ? (t - a.timestamp) / span : 0.0;
  const Eigen::Quaterniond qa(a.world_from_camera.linear()), qb(b.world_from_camera.linear());
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = qa.slerp(w, qb).toRotationMatrix();
  pose.translation() = (1 - w) * a.world_from_camera.translation() + w * b.world_from_camera.translation();
  return pose;
}

}  // namespace vitrine
