#pragma once
// Trajectory accuracy as evo (github.com/MichaelGrupp/evo) computes it: timestamp association
// (evo.core.sync.associate_trajectories), Umeyama alignment (SE(3), Sim(3), or the first poses
// made equal: evo's --align_origin), APE on the translation part (ATE) and RPE (translation in
// metres, rotation angle in degrees) for a delta in frames or metres of travelled path
// (evo.core.filters.filter_pairs_by_index / filter_pairs_by_path), consecutive or all pairs.
#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/core/trajectory_io.h"

namespace vitrine::eval {

enum class TrajectoryAlignment { kNone, kSe3, kSim3, kOrigin };
enum class RpeUnit { kFrames, kMetres };

// "none", "se3", "sim3", "origin" (and back); OptionsError naming --align otherwise.
TrajectoryAlignment ParseTrajectoryAlignment(const std::string& name);
std::string TrajectoryAlignmentName(TrajectoryAlignment a);
// "frames", "m"; OptionsError naming --rpe-unit otherwise.
RpeUnit ParseRpeUnit(const std::string& name);
std::string RpeUnitName(RpeUnit u);

struct TrajectoryEvalOptions {
  TrajectoryAlignment align = TrajectoryAlignment::kSe3;
  double max_dt = 0.02;     // --max-dt: largest |t_gt - (t_est + offset)| of an associated pair [s]
  double offset = 0;        // --offset: added to the estimate's timestamps [s]
  double rpe_delta = 1;     // --rpe-delta
  RpeUnit rpe_unit = RpeUnit::kFrames;  // --rpe-unit
  bool rpe_all_pairs = false;           // --rpe-all-pairs
  double rpe_rel_tol = 0.1;             // all-pairs path tolerance as a fraction of the delta (evo's default)
  // Throws OptionsError naming the flag of every bad value.
  void Check() const;
};

// evo's statistics of an error array: numpy mean, median, population std, min, max,
// sse = sum of squares, rmse = sqrt(sse / n).
struct ErrorStats {
  std::size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, sse = 0;
};
// Throws Error for an empty array (a caller's bug: callers check for pairs first).
ErrorStats ComputeErrorStats(const std::vector<double>& errors);

// Index pairs (into the first and second trajectory) of associated poses, in evo's order.
struct Association {
  std::vector<std::size_t> first, second;
  std::size_t size() const { return first.size(); }
};
// evo.core.sync.associate_trajectories(first, second, max_diff, offset_2): the shorter trajectory
// is walked (the second one when both are equally long); each of its poses is paired with the pose
// of the other one whose timestamp (the second trajectory's shifted by `offset`) is nearest, the
// earliest one on a tie, when that difference is <= max_diff. A pose of the longer trajectory may be
// paired more than once (evo does not make the pairs one-to-one). Timestamps must be sorted (the
// readers guarantee it). Pairs come in the walked trajectory's order. May be empty.
Association AssociateTrajectories(const std::vector<double>& first_stamps, const std::vector<double>& second_stamps,
                                  double max_diff, double offset);

// A similarity transform y = scale * R * x + t.
struct Sim3 {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double scale = 1;
  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return scale * (rotation * x) + translation; }
};
// Least-squares (Umeyama 1991) transform taking the columns of `from` onto those of `to`, with or
// without scale. Throws Error (evo's condition) when the cross-covariance has rank < 2, i.e.
// fewer than 3 points or all on one line; callers check with UmeyamaPossible first.
Sim3 UmeyamaAlignment(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to, bool with_scale);
bool UmeyamaPossible(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to);

struct TrajectoryEvalResult {
  std::string gt_name, est_name;
  TrajectoryEvalOptions options;
  std::size_t gt_poses = 0, est_poses = 0;
  Association association;                 // first = ground truth, second = estimate
  std::vector<double> stamps;              // ground-truth timestamp of each pair
  std::vector<Eigen::Isometry3d> gt;       // associated ground-truth poses
  std::vector<Eigen::Matrix4d> est;        // associated estimate poses after alignment (scaled with Sim(3))
  Sim3 alignment;                          // applied to the estimate
  std::vector<double> ate_errors;          // |p_gt - p_est| per pair [m]
  ErrorStats ate;
  std::vector<std::pair<std::size_t, std::size_t>> rpe_pairs;  // indices into the pair lists above
  std::vector<double> rpe_trans_errors;    // [m]
  std::vector<double> rpe_rot_errors_deg;  // [deg]
  ErrorStats rpe_trans, rpe_rot_deg;
  double gt_path_length = 0;               // travelled path of the associated ground truth [m]
};

// Associates `est` with `gt` (gt first, as evo_ape/evo_rpe do), aligns the estimate and computes
// ATE and RPE. The names are used in messages: InputError naming est_name when no pose pair is
// found or there are too few (or collinear) pairs for the alignment; OptionsError naming
// --rpe-delta when the delta gives no RPE pair.
TrajectoryEvalResult EvaluateTrajectory(const Trajectory& gt, const Trajectory& est, const TrajectoryEvalOptions& options,
                                        const std::string& gt_name, const std::string& est_name);

// RPE index pairs over `poses` (evo.core.metrics.id_pairs_from_delta): frames: (i, i + delta)
// every delta-th pose, or for every i with --rpe-all-pairs; metres: consecutive poses each time the
// accumulated path reaches delta, or with all pairs for every i the j > i whose path from i is
// nearest delta, kept when within delta * rel_tol.
std::vector<std::pair<std::size_t, std::size_t>> RpePairs(const std::vector<Eigen::Matrix4d>& poses, double delta,
                                                          RpeUnit unit, bool all_pairs, double rel_tol);

// --- Reading trajectories ---------------------------------------------------------------------
enum class TrajectoryFormat { kTum, kKitti, kEuroc };
std::string TrajectoryFormatName(TrajectoryFormat f);

// The format of `path`: ".csv" = EuRoC ground truth (`t[ns], px, py, pz, qw, qx, qy, qz, ...`),
// otherwise by the number of values on the first data line: 8 = TUM, 12 = KITTI.
// Throws InputError naming the file when it is neither.
TrajectoryFormat DetectTrajectoryFormat(const fs::path& path);

// EuRoC state ground truth (state_groundtruth_estimate0/data.csv): comma-separated, at least
// 8 values a line, timestamp in nanoseconds (converted to seconds), quaternion w first.
// Throws InputError naming the file and line for malformed lines, non-finite values, decreasing
// timestamps (repeats are kept, as evo keeps them) and non-unit quaternions.
Trajectory ParseEurocTrajectory(const std::string& text, const std::string& name);

// One timestamp [s] per line (KITTI's times.txt), not decreasing; InputError naming the file otherwise.
std::vector<double> ReadTimestamps(const fs::path& path);

struct LoadedTrajectory {
  Trajectory poses;
  TrajectoryFormat format = TrajectoryFormat::kTum;
  bool index_stamps = false;  // KITTI without times: timestamps are the line indices 0, 1, 2, ...
};
// Reads `path` in its detected format with the core readers (TUM: repeated timestamps allowed, as
// evo reads them; association then pairs the first of equal stamps); a KITTI file gets the timestamps
// of `times` when that is not empty (InputError naming `times` when the counts differ).
LoadedTrajectory LoadTrajectory(const fs::path& path, const fs::path& times = {});

}  // namespace vitrine::eval
