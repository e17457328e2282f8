#include "vitrine/slam/local_mapper.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <set>

#include <spdlog/spdlog.h>

#include "vitrine/core/error.h"
#include "vitrine/slam/bundle_adjustment.h"
#include "vitrine/slam/matching.h"

namespace vitrine::slam {

void LocalMapperOptions::Check() const {
  ProblemList problems("local mapper options");
  problems.Require(ba_keyframes >= 2, "local BA needs at least 2 keyframes");
  problems.Require(ba_iterations >= 1, "local BA needs at least 1 iteration");
  problems.Require(snapshot_keyframes >= 1, "the tracker's local map needs at least 1 keyframe");
  problems.Require(min_new_points >= 0, "new points per keyframe must not be negative");
  problems.Require(fuse_neighbours >= 0, "fuse neighbours must not be negative");
  problems.ThrowIfAny();
}

namespace {
using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
}  // namespace

struct LocalMapper::Impl {
  SequenceInfo info;
  LocalMapperOptions options;
  ScalePyramid pyramid;
  double baseline, close_depth;
  Map map;
  MapperStats stats;
  std::deque<int> recent_points;

  ObservationModel model;

  Impl(const SequenceInfo& i, const LocalMapperOptions& o, const ObservationModel& m, double c)
      : info(i), options(o), pyramid(*m.pyramid), baseline(m.bf / i.camera.fx), close_depth(c), model(m) {
    model.pyramid = &pyramid;
  }

  void CreatePoints(Keyframe& kf) {
    const FrameFeatures& f = *kf.features;
    std::vector<std::pair<float, int>> by_depth;
    for (std::size_t k = 0; k < f.size(); ++k) {
      if (kf.points[k] < 0 && f.depth[k] > 0) by_depth.emplace_back(f.depth[k], static_cast<int>(k));
    }
    std::sort(by_depth.begin(), by_depth.end());
    const Eigen::Isometry3d world_from_camera = kf.camera_from_world.inverse();
    int created = 0;
    for (const auto& [z, k] : by_depth) {
      if (z > close_depth && created >= options.min_new_points) break;
      MapPoint mp;
      mp.id = map.NewPointId();
      mp.position = world_from_camera * info.camera.Backproject(f.pixels[k].x(), f.pixels[k].y(), z);
      mp.first_keyframe = kf.id;
      mp.reference_keyframe = kf.id;
      const int id = mp.id;
      map.points().emplace(id, std::move(mp));
      map.AddObservation(kf.id, k, id);
      map.UpdatePoint(id, pyramid);
      recent_points.push_back(id);
      ++created;
    }
    stats.points_created += created;
  }

  // Projects `point_ids` into keyframe `target`: where a keypoint matches, the point joins it
  // (or is merged with the point already there).
  void FuseInto(int target_id, const std::vector<int>& point_ids) {
    Keyframe* target = map.FindKeyframe(target_id);
    if (!target) return;
    const FrameFeatures& f = *target->features;
    const Eigen::Vector3d center = target->Center();
    const double bf = info.camera.fx * baseline;
    for (int id : point_ids) {
      MapPoint* mp = map.FindPoint(id);
      if (!mp || mp->observations.count(target_id)) continue;
      const Eigen::Vector3d pc = target->camera_from_world * mp->position;
      if (pc.z() <= 0.05) continue;
      const Eigen::Vector2d uv = info.camera.Project(pc);
      if (uv.x() < f.min_u || uv.x() >= f.max_u || uv.y() < f.min_v || uv.y() >= f.max_v) continue;
      const Eigen::Vector3d ray = mp->position - center;
      const double distance = ray.norm();
      if (distance < 0.8 * mp->min_distance || distance > 1.2 * mp->max_distance) continue;
      if (ray.dot(mp->normal) < 0.5 * distance) continue;
      const int level = PredictLevel(distance, mp->max_distance, pyramid);
      const double radius = 3.0 * pyramid.scale[level];
      const double right_u = uv.x() - bf / pc.z();
      int best = 1 << 30, best_k = -1;
      for (int k : f.InArea(uv.x(), uv.y(), radius, std::max(0, level - 1), level + 1)) {
        const double s2 = pyramid.inv_sigma2[f.keypoints[k].octave];
        const double du = uv.x() - f.pixels[k].x(), dv = uv.y() - f.pixels[k].y();
        double e2 = du * du + dv * dv;
        double limit = 5.99;
        if (std::isfinite(f.right_u[k])) {
          const double dr = right_u - f.right_u[k];
          e2 += dr * dr;
          limit = 7.8;
        }
        if (e2 * s2 > limit) continue;
        const int d = DescriptorDistance(mp->descriptor.data(), f.descriptors.ptr(k));
        if (d < best) best = d, best_k = k;
      }
      if (best_k < 0 || best > kMatchLow) continue;
      const int existing = target->points[best_k];
      if (existing >= 0 && existing != id) {
        MapPoint* other = map.FindPoint(existing);
        if (!other) {
          map.AddObservation(target_id, best_k, id);
        } else if (other->observations.size() > mp->observations.size()) {
          map.ReplacePoint(id, existing);
          map.UpdatePoint(existing, pyramid);
        } else {
          map.ReplacePoint(existing, id);
          map.UpdatePoint(id, pyramid);
        }
        ++stats.points_fused;
      } else if (existing < 0) {
        map.AddObservation(target_id, best_k, id);
        map.UpdatePoint(id, pyramid);
        ++stats.points_fused;
      }
    }
  }

  void Fuse(int kf_id) {
    std::vector<int> neighbours = map.BestCovisible(kf_id, options.fuse_neighbours);
    std::set<int> targets(neighbours.begin(), neighbours.end());
    for (int n : neighbours) {
      for (int second : map.BestCovisible(n, 5)) {
        if (second != kf_id) targets.insert(second);
      }
    }
    Keyframe* kf = map.FindKeyframe(kf_id);
    std::vector<int> own;
    for (int p : kf->points) {
      if (p >= 0) own.push_back(p);
    }
    for (int t : targets) FuseInto(t, own);
    std::vector<int> theirs;
    std::set<int> seen;
    for (int t : targets) {
      const Keyframe* other = map.FindKeyframe(t);
      if (!other) continue;
      for (int p : other->points) {
        if (p >= 0 && seen.insert(p).second) theirs.push_back(p);
      }
    }
    FuseInto(kf_id, theirs);
    kf = map.FindKeyframe(kf_id);
    for (int p : kf->points) {
      if (p >= 0) map.UpdatePoint(p, pyramid);
    }
    map.UpdateCovisibility(kf_id);
    for (int t : targets) map.UpdateCovisibility(t);
  }

  void LocalBundle(int kf_id) {
    const auto start = Clock::now();
    std::vector<int> local = {kf_id};
    for (int n : map.BestCovisible(kf_id, options.ba_keyframes - 1)) local.push_back(n);
    std::set<int> local_set(local.begin(), local.end());
    std::vector<int> point_ids;
    std::set<int> point_set;
    for (int k : local) {
      const Keyframe* kf = map.FindKeyframe(k);
      for (int p : kf->points) {
        if (p >= 0 && map.FindPoint(p) && point_set.insert(p).second) point_ids.push_back(p);
      }
    }
    std::vector<int> fixed;
    std::set<int> fixed_set;
    for (int p : point_ids) {
      for (const auto& [k, _] : map.FindPoint(p)->observations) {
        if (!local_set.count(k) && fixed_set.insert(k).second) fixed.push_back(k);
      }
    }
    std::sort(fixed.begin(), fixed.end());
    if (fixed.size() > 20) fixed.resize(20);  // the oldest observers anchor the window
    fixed_set = std::set<int>(fixed.begin(), fixed.end());
    // The very first keyframe anchors the gauge when nothing else is fixed.
    BundleProblem problem;
    problem.camera = info.camera;
    problem.baseline = baseline;
    std::unordered_map<int, int> pose_index;
    auto add_pose = [&](int k, bool is_fixed) {
      pose_index[k] = static_cast<int>(problem.poses.size());
      problem.poses.push_back(map.FindKeyframe(k)->camera_from_world);
      problem.pose_fixed.push_back(is_fixed);
    };
    const bool anchor_first = fixed.empty();
    for (int k : local) add_pose(k, anchor_first && k == 0);
    for (int k : fixed) add_pose(k, true);
    if (anchor_first && !pose_index.count(0)) problem.pose_fixed[problem.poses.size() - 1] = true;
    std::vector<std::pair<int, int>> obs_of;  // (keyframe, point) per observation
    for (std::size_t i = 0; i < point_ids.size(); ++i) {
      const MapPoint* mp = map.FindPoint(point_ids[i]);
      problem.points.push_back(mp->position);
      for (const auto& [k, keypoint] : mp->observations) {
        auto it = pose_index.find(k);
        if (it == pose_index.end()) continue;
        const FrameFeatures& f = *map.FindKeyframe(k)->features;
        problem.observations.push_back(model.Make(f, keypoint, it->second, static_cast<int>(i)));
        obs_of.emplace_back(k, point_ids[i]);
      }
    }
    if (problem.observations.empty() || problem.poses.size() < 2) return;
    BundleOptions ba;
    ba.max_iterations = options.ba_iterations;
    const BundleReport report = SolveBundle(problem, ba);
    {
      int free_poses = 0;
      for (bool f : problem.pose_fixed) free_poses += !f;
      const Eigen::Isometry3d before = map.FindKeyframe(kf_id)->camera_from_world;
      const Eigen::Isometry3d after = problem.poses[pose_index[kf_id]];
      spdlog::debug("local BA kf {}: {} poses ({} free), {} points, {} obs, rms {:.2f} -> {:.2f}, {} inliers, {} it, kf moved {:.4f} m",
                    kf_id, problem.poses.size(), free_poses, problem.points.size(), problem.observations.size(),
                    report.initial_rms_px, report.final_rms_px, report.inliers, report.iterations,
                    (before.inverse().translation() - after.inverse().translation()).norm());
    }
    for (const auto& [k, index] : pose_index) {
      if (!problem.pose_fixed[index]) map.FindKeyframe(k)->camera_from_world = problem.poses[index];
    }
    for (std::size_t i = 0; i < point_ids.size(); ++i) map.FindPoint(point_ids[i])->position = problem.points[i];
    for (std::size_t i = 0; i < obs_of.size(); ++i) {
      if (!report.inlier[i]) map.EraseObservation(obs_of[i].first, obs_of[i].second);
    }
    for (int p : point_ids) {
      if (map.FindPoint(p)) map.UpdatePoint(p, pyramid);
    }
    for (int k : local) map.UpdateCovisibility(k);
    stats.ba_seconds += Since(start);
  }

  void CullPoints(int kf_id) {
    const int min_obs = 3;
    std::deque<int> kept;
    for (int id : recent_points) {
      MapPoint* mp = map.FindPoint(id);
      if (!mp) continue;
      const double ratio = static_cast<double>(mp->found) / std::max(1, mp->visible);
      const int age = kf_id - mp->first_keyframe;
      if (ratio < 0.25 || (age >= 2 && static_cast<int>(mp->observations.size()) < min_obs)) {
        map.ErasePoint(id);
        ++stats.points_culled;
      } else if (age < 3) {
        kept.push_back(id);
      }
    }
    recent_points.swap(kept);
  }

  std::shared_ptr<const LocalMapSnapshot> Snapshot(int kf_id) {
    std::vector<int> local = {kf_id};
    std::set<int> local_set = {kf_id};
    for (int n : map.BestCovisible(kf_id, options.snapshot_keyframes)) {
      if (local_set.insert(n).second) local.push_back(n);
    }
    for (std::size_t i = 0; i < local.size() && static_cast<int>(local.size()) < 2 * options.snapshot_keyframes; ++i) {
      for (int n : map.BestCovisible(local[i], 5)) {
        if (local_set.insert(n).second) local.push_back(n);
      }
    }
    // Recent keyframes in time order too (a newly explored area has little covisibility yet).
    for (int k = kf_id - 1; k >= 0 && k >= kf_id - 5; --k) {
      if (map.FindKeyframe(k) && local_set.insert(k).second) local.push_back(k);
    }
    return SnapshotOf(kf_id, local, 10);
  }

  // Every keyframe and point, all keyframes offered for relocalisation (a reloaded map).
  std::shared_ptr<const LocalMapSnapshot> WholeSnapshot() {
    std::vector<int> all;
    for (const auto& [id, kf] : map.keyframes()) all.push_back(id);
    std::sort(all.begin(), all.end(), std::greater<int>());
    if (all.empty()) return std::make_shared<LocalMapSnapshot>();
    return SnapshotOf(all.front(), all, static_cast<int>(all.size()));
  }

  std::shared_ptr<const LocalMapSnapshot> SnapshotOf(int kf_id, const std::vector<int>& local, int relocalisation_views) {
    auto snap = std::make_shared<LocalMapSnapshot>();
    const Keyframe* kf = map.FindKeyframe(kf_id);
    snap->reference_keyframe = kf_id;
    snap->reference_pose = kf->camera_from_world;
    snap->reference_features = kf->features;
    snap->reference_points = kf->points;
    std::set<int> seen;
    for (int k : local) {
      const Keyframe* other = map.FindKeyframe(k);
      for (int p : other->points) {
        if (p < 0 || !seen.insert(p).second) continue;
        const MapPoint* mp = map.FindPoint(p);
        if (!mp) continue;
        TrackPoint tp;
        tp.id = p;
        tp.position = mp->position;
        tp.descriptor = mp->descriptor;
        tp.normal = mp->normal;
        tp.min_distance = mp->min_distance;
        tp.max_distance = mp->max_distance;
        // ORB-SLAM's count: an observation with depth (stereo / RGB-D) counts twice.
        tp.observations = 0;
        for (const auto& [observer, keypoint] : mp->observations) {
          const Keyframe* o = map.FindKeyframe(observer);
          tp.observations += o && std::isfinite(o->features->right_u[static_cast<std::size_t>(keypoint)]) ? 2 : 1;
        }
        snap->index_of[p] = static_cast<int>(snap->points.size());
        snap->points.push_back(tp);
      }
    }
    std::vector<int> by_recency = local;
    std::sort(by_recency.begin(), by_recency.end(), std::greater<int>());
    for (int k : by_recency) {
      if (static_cast<int>(snap->keyframes.size()) >= relocalisation_views) break;
      const Keyframe* other = map.FindKeyframe(k);
      snap->keyframes.push_back({k, other->camera_from_world, other->features, other->points});
    }
    snap->map_keyframes = static_cast<int>(map.keyframes().size());
    snap->map_points = static_cast<int>(map.points().size());
    return snap;
  }
};

LocalMapper::LocalMapper(const SequenceInfo& info, const LocalMapperOptions& options, const ObservationModel& model,
                         double close_depth) {
  options.Check();
  impl_ = std::make_unique<Impl>(info, options, model, close_depth);
}
LocalMapper::~LocalMapper() = default;
const Map& LocalMapper::map() const { return impl_->map; }
const MapperStats& LocalMapper::stats() const { return impl_->stats; }

std::shared_ptr<const LocalMapSnapshot> LocalMapper::Adopt(Map map) {
  impl_->map = std::move(map);
  impl_->recent_points.clear();
  impl_->stats.keyframes = static_cast<int>(impl_->map.keyframes().size());
  impl_->stats.points = static_cast<int>(impl_->map.points().size());
  return impl_->WholeSnapshot();
}

std::shared_ptr<const LocalMapSnapshot> LocalMapper::Process(const KeyframeMessage& message) {
  Impl& s = *impl_;
  const auto start = Clock::now();
  Map& map = s.map;
  for (const auto& [id, count] : message.visible) {
    if (MapPoint* mp = map.FindPoint(id)) mp->visible += count;
  }
  for (const auto& [id, count] : message.found) {
    if (MapPoint* mp = map.FindPoint(id)) mp->found += count;
  }
  Keyframe kf;
  kf.id = message.id;
  kf.frame_index = message.frame_index;
  kf.timestamp = message.timestamp;
  kf.features = message.features;
  kf.images = message.images;
  kf.camera_from_world = message.camera_from_world;
  kf.points.assign(message.features->size(), -1);
  map.keyframes().emplace(kf.id, std::move(kf));
  map.SetNextIds(std::max(map.next_keyframe(), message.id + 1), map.next_point());
  Keyframe& inserted = *map.FindKeyframe(message.id);
  for (std::size_t k = 0; k < message.points.size(); ++k) {
    const int p = message.points[k];
    if (p >= 0 && map.FindPoint(p)) map.AddObservation(message.id, static_cast<int>(k), p);
  }
  for (int p : inserted.points) {
    if (p >= 0) map.UpdatePoint(p, s.pyramid);
  }
  map.UpdateCovisibility(message.id);
  s.CullPoints(message.id);
  s.CreatePoints(*map.FindKeyframe(message.id));
  map.UpdateCovisibility(message.id);
  if (map.keyframes().size() > 1) {
    s.Fuse(message.id);
    s.LocalBundle(message.id);
  }
  s.stats.keyframes = static_cast<int>(map.keyframes().size());
  s.stats.points = static_cast<int>(map.points().size());
  auto snapshot = s.Snapshot(message.id);
  s.stats.total_seconds += Since(start);
  return snapshot;
}

}  // namespace vitrine::slam
