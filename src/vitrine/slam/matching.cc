#include "vitrine/slam/matching.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace vitrine::slam {

int PredictLevel(double distance, double max_distance, const ScalePyramid& pyramid) {
  if (distance <= 0) return 0;
  const double ratio = max_distance / distance;
  const double log_scale = std::log(pyramid.scale.size() > 1 ? pyramid.scale[1] : 1.2);
  int level = static_cast<int>(std::ceil(std::log(std::max(ratio, 1e-9)) / log_scale));
  return std::clamp(level, 0, static_cast<int>(pyramid.scale.size()) - 1);
}

void KeepConsistentOrientation(std::vector<std::pair<int, int>>& pairs, const std::vector<float>& angle_difference) {
  constexpr int kBins = 30;
  std::array<std::vector<int>, kBins> bins;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    float d = angle_difference[i];
    while (d < 0) d += 360.0f;
    while (d >= 360.0f) d -= 360.0f;
    const int bin = std::min(kBins - 1, static_cast<int>(d * kBins / 360.0f));
    bins[bin].push_back(static_cast<int>(i));
  }
  int m1 = -1, m2 = -1, m3 = -1;
  auto size_of = [&](int b) { return b < 0 ? -1 : static_cast<int>(bins[b].size()); };
  for (int b = 0; b < kBins; ++b) {
    const int s = static_cast<int>(bins[b].size());
    if (s > size_of(m1)) m3 = m2, m2 = m1, m1 = b;
    else if (s > size_of(m2)) m3 = m2, m2 = b;
    else if (s > size_of(m3)) m3 = b;
  }
  // ORB-SLAM: the second and third bins count only when they hold at least 10 % of the first.
  if (size_of(m2) < 0.1 * size_of(m1)) m2 = m3 = -1;
  else if (size_of(m3) < 0.1 * size_of(m1)) m3 = -1;
  std::vector<char> keep(pairs.size(), 0);
  for (int b : {m1, m2, m3}) {
    if (b < 0) continue;
    for (int i : bins[b]) keep[i] = 1;
  }
  std::vector<std::pair<int, int>> kept;
  kept.reserve(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (keep[i]) kept.push_back(pairs[i]);
  }
  pairs.swap(kept);
}

std::vector<std::pair<int, int>> SearchByProjection(const std::vector<ProjectedCandidate>& candidates,
                                                    const Eigen::Isometry3d& camera_from_world, const FrameFeatures& frame,
                                                    const PinholeCamera& camera, const ScalePyramid& pyramid,
                                                    const ProjectionSearchOptions& options, std::vector<char>& taken) {
  const int levels = static_cast<int>(pyramid.scale.size());
  // Best candidate per keypoint (a keypoint may be claimed by several candidates; keep the closest).
  std::vector<int> best_candidate(frame.size(), -1);
  std::vector<int> best_distance(frame.size(), std::numeric_limits<int>::max());
  const double bf = camera.fx * options.baseline;
  for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
    const ProjectedCandidate& c = candidates[ci];
    const Eigen::Vector3d pc = camera_from_world * c.world;
    if (pc.z() <= 1e-6) continue;
    const Eigen::Vector2d uv = camera.Project(pc);
    if (uv.x() < frame.min_u || uv.x() >= frame.max_u || uv.y() < frame.min_v || uv.y() >= frame.max_v) continue;
    double radius = options.radius * pyramid.scale[std::clamp(c.level, 0, levels - 1)];
    if (options.scale_by_view) radius *= c.view_cos > 0.998 ? 2.5 : 4.0;
    const int min_level = std::max(0, c.level - options.level_window);
    const int max_level = std::min(levels - 1, c.level + options.level_window);
    const std::vector<int> near = frame.InArea(uv.x(), uv.y(), radius, min_level, max_level);
    if (near.empty()) continue;
    const double right_u = bf > 0 ? uv.x() - bf / pc.z() : 0;
    int best = std::numeric_limits<int>::max(), second = std::numeric_limits<int>::max();
    int best_k = -1, best_level = -1, second_level = -1;
    for (int k : near) {
      if (taken[k]) continue;
      if (bf > 0 && std::isfinite(frame.right_u[k]) && std::abs(right_u - frame.right_u[k]) > radius) continue;
      const int d = DescriptorDistance(c.descriptor, frame.descriptors.ptr(k));
      if (d < best) {
        second = best, second_level = best_level;
        best = d, best_k = k, best_level = frame.keypoints[k].octave;
      } else if (d < second) {
        second = d, second_level = frame.keypoints[k].octave;
      }
    }
    if (best_k < 0 || best > options.max_distance) continue;
    if (options.ratio < 1.0 && best_level == second_level && best > options.ratio * second) continue;
    if (best < best_distance[best_k]) {
      best_distance[best_k] = best;
      best_candidate[best_k] = static_cast<int>(ci);
    }
  }
  std::vector<std::pair<int, int>> pairs;
  std::vector<float> angle_difference;
  for (std::size_t k = 0; k < frame.size(); ++k) {
    if (best_candidate[k] < 0) continue;
    pairs.emplace_back(best_candidate[k], static_cast<int>(k));
    angle_difference.push_back(candidates[best_candidate[k]].angle - frame.keypoints[k].angle);
  }
  if (options.check_orientation) KeepConsistentOrientation(pairs, angle_difference);
  for (const auto& [ci, k] : pairs) taken[k] = 1;
  return pairs;
}

std::vector<std::pair<int, int>> MatchByDescriptor(const FrameFeatures& a, const FrameFeatures& b, double ratio,
                                                   int max_distance, bool check_orientation) {
  std::vector<int> best_of_b(b.size(), -1), best_dist_b(b.size(), std::numeric_limits<int>::max());
  std::vector<int> best_of_a(a.size(), -1);
  for (std::size_t i = 0; i < a.size(); ++i) {
    const unsigned char* da = a.descriptors.ptr(static_cast<int>(i));
    int best = std::numeric_limits<int>::max(), second = std::numeric_limits<int>::max(), best_j = -1;
    for (std::size_t j = 0; j < b.size(); ++j) {
      const int d = DescriptorDistance(da, b.descriptors.ptr(static_cast<int>(j)));
      if (d < best) second = best, best = d, best_j = static_cast<int>(j);
      else if (d < second) second = d;
      if (d < best_dist_b[j]) best_dist_b[j] = d, best_of_b[j] = static_cast<int>(i);
    }
    if (best_j >= 0 && best <= max_distance && best < ratio * second) best_of_a[i] = best_j;
  }
  std::vector<std::pair<int, int>> pairs;
  std::vector<float> angle_difference;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const int j = best_of_a[i];
    if (j < 0 || best_of_b[j] != static_cast<int>(i)) continue;
    pairs.emplace_back(static_cast<int>(i), j);
    angle_difference.push_back(a.keypoints[i].angle - b.keypoints[j].angle);
  }
  if (check_orientation) KeepConsistentOrientation(pairs, angle_difference);
  return pairs;
}

Observation ObservationModel::Make(const FrameFeatures& f, int keypoint, int pose, int point) const {
  Observation o;
  o.pose = pose;
  o.point = point;
  o.pixel = f.pixels[keypoint];
  o.right_u = f.right_u[keypoint];
  o.sigma2 = pyramid->sigma2[f.keypoints[keypoint].octave];
  if (rgbd && std::isfinite(o.right_u) && f.depth[keypoint] > 0) {
    const double z = f.depth[keypoint];
    const double sigma_z = depth_noise_scale * (0.0012 + 0.0019 * (z - 0.4) * (z - 0.4));
    o.disparity_sigma = bf * sigma_z / (z * z);
  }
  return o;
}

}  // namespace vitrine::slam
