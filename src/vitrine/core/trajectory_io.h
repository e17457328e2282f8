#pragma once
// Camera trajectories in TUM (`t tx ty tz qx qy qz qw`, camera-to-world) and
// KITTI (12 numbers: row-major 3x4 [R|t], camera-to-world) text formats.
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"

namespace vitrine {

struct StampedPose {
  double timestamp = 0;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
};
using Trajectory = std::vector<StampedPose>;

// Throws InputError naming the file and line for malformed lines, timestamps that do not
// increase, and for a file without poses; '#' lines are comments. With
// `allow_repeated_timestamps` a timestamp may equal the previous one (real ground-truth files
// have such repeats, and evo reads them); decreasing timestamps are refused either way.
Trajectory ReadTumTrajectory(const fs::path& path, bool allow_repeated_timestamps = false);
// The same, from the file's text (`name` is used in error messages).
Trajectory ParseTumTrajectory(const std::string& text, const std::string& name, bool allow_repeated_timestamps = false);

// Pose at time t (trajectory sorted by time): linear/slerp interpolation between the
// neighbouring samples unless both are more than `max_gap` away (a hole in the
// ground truth); the nearest sample within `max_gap` outside the span; nullopt otherwise.
std::optional<Eigen::Isometry3d> PoseAt(const Trajectory& trajectory, double t, double max_gap);
void WriteTumTrajectory(const fs::path& path, const Trajectory& trajectory);
// KITTI files have no timestamps: poses get 0, 1, 2, ... unless `times` is given.
Trajectory ReadKittiTrajectory(const fs::path& path);
Trajectory ParseKittiTrajectory(const std::string& text, const std::string& name);
void WriteKittiTrajectory(const fs::path& path, const Trajectory& trajectory);

}  // namespace vitrine
