#include "vitrine/slam/map.h"

#include <algorithm>
#include <cstring>

namespace vitrine::slam {

Keyframe* Map::FindKeyframe(int id) {
  auto it = keyframes_.find(id);
  return it == keyframes_.end() ? nullptr : &it->second;
}

MapPoint* Map::FindPoint(int id) {
  auto it = points_.find(id);
  return it == points_.end() || it->second.bad ? nullptr : &it->second;
}

void Map::AddObservation(int keyframe, int keypoint, int point) {
  Keyframe* kf = FindKeyframe(keyframe);
  MapPoint* mp = FindPoint(point);
  if (!kf || !mp) return;
  if (kf->points[keypoint] >= 0 && kf->points[keypoint] != point) EraseObservation(keyframe, kf->points[keypoint]);
  kf->points[keypoint] = point;
  mp->observations[keyframe] = keypoint;
}

void Map::EraseObservation(int keyframe, int point) {
  MapPoint* mp = FindPoint(point);
  Keyframe* kf = FindKeyframe(keyframe);
  if (mp) {
    auto it = mp->observations.find(keyframe);
    if (it != mp->observations.end()) {
      if (kf && it->second < static_cast<int>(kf->points.size()) && kf->points[it->second] == point) kf->points[it->second] = -1;
      mp->observations.erase(it);
    }
    if (mp->observations.empty()) ErasePoint(point);
  }
}

void Map::ErasePoint(int point) {
  auto it = points_.find(point);
  if (it == points_.end()) return;
  for (const auto& [kf_id, keypoint] : it->second.observations) {
    Keyframe* kf = FindKeyframe(kf_id);
    if (kf && kf->points[keypoint] == point) kf->points[keypoint] = -1;
  }
  points_.erase(it);
}

void Map::ReplacePoint(int from, int into) {
  if (from == into) return;
  auto it = points_.find(from);
  MapPoint* target = FindPoint(into);
  if (it == points_.end() || !target) return;
  const auto observations = it->second.observations;
  for (const auto& [kf_id, keypoint] : observations) {
    Keyframe* kf = FindKeyframe(kf_id);
    if (!kf) continue;
    if (target->observations.count(kf_id)) {
      kf->points[keypoint] = -1;
    } else {
      kf->points[keypoint] = into;
      target->observations[kf_id] = keypoint;
    }
  }
  target->visible += it->second.visible;
  target->found += it->second.found;
  points_.erase(it);
}

void Map::UpdatePoint(int point, const ScalePyramid& pyramid) {
  MapPoint* mp = FindPoint(point);
  if (!mp || mp->observations.empty()) return;
  // Representative descriptor: least median distance to the others.
  std::vector<const unsigned char*> descriptors;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (const auto& [kf_id, keypoint] : mp->observations) {
    const Keyframe* kf = FindKeyframe(kf_id);
    if (!kf) continue;
    descriptors.push_back(kf->features->descriptors.ptr(keypoint));
    normal += (mp->position - kf->Center()).normalized();
  }
  if (descriptors.empty()) return;
  const std::size_t n = descriptors.size();
  int best = 0, best_median = 1 << 30;
  std::vector<int> row(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) row[j] = i == j ? 0 : DescriptorDistance(descriptors[i], descriptors[j]);
    std::nth_element(row.begin(), row.begin() + (n - 1) / 2, row.end());
    const int median = row[(n - 1) / 2];
    if (median < best_median) best_median = median, best = static_cast<int>(i);
  }
  std::memcpy(mp->descriptor.data(), descriptors[best], 32);
  mp->normal = normal.normalized();
  const Keyframe* ref = FindKeyframe(mp->reference_keyframe);
  if (!ref) ref = FindKeyframe(mp->observations.begin()->first);
  if (ref) {
    auto obs = mp->observations.find(ref->id);
    const int level = obs != mp->observations.end() ? ref->features->keypoints[obs->second].octave : 0;
    const double distance = (mp->position - ref->Center()).norm();
    mp->max_distance = distance * pyramid.scale[level];
    mp->min_distance = mp->max_distance / pyramid.scale.back();
  }
}

void Map::UpdateCovisibility(int keyframe) {
  Keyframe* kf = FindKeyframe(keyframe);
  if (!kf) return;
  std::map<int, int> counts;
  for (int point : kf->points) {
    if (point < 0) continue;
    const MapPoint* mp = FindPoint(point);
    if (!mp) continue;
    for (const auto& [other, _] : mp->observations) {
      if (other != keyframe) ++counts[other];
    }
  }
  for (const auto& [other, _] : kf->covisibility) {
    if (!counts.count(other)) {
      if (Keyframe* o = FindKeyframe(other)) o->covisibility.erase(keyframe);
    }
  }
  kf->covisibility = counts;
  for (const auto& [other, weight] : counts) {
    if (Keyframe* o = FindKeyframe(other)) o->covisibility[keyframe] = weight;
  }
}

std::vector<int> Map::BestCovisible(int keyframe, int count, int min_weight) const {
  auto it = keyframes_.find(keyframe);
  if (it == keyframes_.end()) return {};
  std::vector<std::pair<int, int>> weighted;
  for (const auto& [other, weight] : it->second.covisibility) {
    if (weight >= min_weight) weighted.emplace_back(weight, other);
  }
  std::sort(weighted.begin(), weighted.end(), [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  std::vector<int> out;
  for (const auto& [weight, other] : weighted) {
    if (static_cast<int>(out.size()) >= count) break;
    out.push_back(other);
  }
  return out;
}

}  // namespace vitrine::slam
