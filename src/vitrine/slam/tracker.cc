#include "vitrine/slam/tracker.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>

#include <spdlog/spdlog.h>

#include "vitrine/core/error.h"
#include "vitrine/slam/bundle_adjustment.h"
#include "vitrine/slam/geometry.h"
#include "vitrine/slam/matching.h"

namespace vitrine::slam {

void TrackerOptions::Check() const {
  features.Check();
  ProblemList problems("tracker options");
  problems.Require(rgbd_virtual_baseline > 0, "the RGB-D virtual baseline must be positive");
  problems.Require(close_depth_baselines > 0, "the close-depth threshold must be positive");
  problems.Require(max_rgbd_depth > 0, "--max-depth must be positive");
  problems.Require(rgbd_depth_noise_scale > 0, "--depth-noise must be positive");
  problems.Require(min_tracked_inliers >= 10, "the tracked-inlier minimum must be at least 10");
  problems.Require(max_frames_between_keyframes >= 0, "the keyframe interval must not be negative");
  problems.Require(keyframe_reference_ratio > 0 && keyframe_reference_ratio < 1, "the keyframe reference ratio must be in (0, 1)");
  problems.ThrowIfAny();
}

std::string ToString(TrackState state) {
  switch (state) {
    case TrackState::kNotInitialised: return "not initialised";
    case TrackState::kOk: return "ok";
    case TrackState::kLost: return "lost";
  }
  return "?";
}

namespace {

struct LastFrame {
  int frame_index = -1;
  std::shared_ptr<const FrameFeatures> features;
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  std::vector<int> point_ids;           // map point per keypoint (inlier), -1
  std::vector<Eigen::Vector3d> world;   // world position per keypoint (map point or back-projection)
  std::vector<char> has_world;
};

}  // namespace

// Features per image: the requested count is for 640x480; larger images get more, in
// proportion to their area (at most twice as many).
FeatureOptions ScaledFeatures(FeatureOptions options, const PinholeCamera& camera) {
  if (camera.width > 0 && camera.height > 0) {
    const double area = double(camera.width) * camera.height / (640.0 * 480.0);
    options.features = static_cast<int>(options.features * std::clamp(area, 1.0, 2.0));
  }
  return options;
}

struct Tracker::Impl {
  SequenceInfo info;
  TrackerOptions options;
  OrbExtractor extractor, right_extractor;
  ScalePyramid pyramid;
  double baseline = 0;     // stereo: real; RGB-D: virtual
  double close_depth = 0;  // metres
  int max_frames = 30;
  ObservationModel model;
  std::shared_ptr<const LocalMapSnapshot> map;
  TrackState state = TrackState::kNotInitialised;
  std::optional<LastFrame> last;
  Eigen::Isometry3d velocity = Eigen::Isometry3d::Identity();
  bool has_velocity = false;
  int next_keyframe_id = 0, last_keyframe_id = -1, last_keyframe_frame = -1;
  int reference_keyframe = -1;  // frames are kept relative to it (the newest keyframe, or the one relocalised against)
  int last_relocalisation_frame = -1000;
  int lost_since = -1;
  bool wide_search = false;
  std::map<int, int> visible, found;

  Impl(const SequenceInfo& i, const TrackerOptions& o)
      : info(i), options(o), extractor(ScaledFeatures(o.features, i.camera)), right_extractor(ScaledFeatures(o.features, i.camera)),
        pyramid(o.features) {
    baseline = info.mode == SensorMode::kStereo ? info.baseline : options.rgbd_virtual_baseline;
    close_depth = options.close_depth_baselines * baseline;
    // RGB-D depth is measured, not triangulated: reliable out to the sensor range used.
    if (info.mode == SensorMode::kRgbd) close_depth = std::max(close_depth, options.max_rgbd_depth);
    max_frames = options.max_frames_between_keyframes;
    model.pyramid = &pyramid;
    model.rgbd = info.mode == SensorMode::kRgbd;
    model.bf = info.camera.fx * baseline;
    model.depth_noise_scale = options.rgbd_depth_noise_scale;
    if (max_frames <= 0) max_frames = 30;
  }

  std::shared_ptr<const FrameFeatures> Extract(const InputFrame& frame) {
    if (info.mode == SensorMode::kStereo) {
      return std::make_shared<const FrameFeatures>(
          ExtractStereoFeatures(extractor, right_extractor, frame.image, frame.right, info.camera, baseline));
    }
    return std::make_shared<const FrameFeatures>(ExtractRgbdFeatures(extractor, frame.image, frame.depth, info.camera,
                                                                     info.distortion, baseline, options.max_rgbd_depth));
  }

  // Pose-only optimisation of `pose` (in place) over matched keypoints and their world points.
  PoseOnlyReport OptimiseMatches(const FrameFeatures& f, const std::vector<int>& keypoints,
                                 const std::vector<Eigen::Vector3d>& world, Eigen::Isometry3d& pose) const {
    std::vector<Observation> obs(keypoints.size());
    for (std::size_t i = 0; i < keypoints.size(); ++i) obs[i] = model.Make(f, keypoints[i], 0, static_cast<int>(i));
    return OptimisePose(pose, world, obs, info.camera, baseline);
  }

  // Matches the last frame's 3D keypoints into the frame (motion model).
  int TrackLastFrame(const FrameFeatures& f, Eigen::Isometry3d& pose, std::vector<int>& match_point,
                     std::vector<Eigen::Vector3d>& match_world, std::vector<char>& matched) {
    const LastFrame& lf = *last;
    for (double radius : {7.0, 14.0}) {
      std::vector<ProjectedCandidate> candidates;
      candidates.reserve(lf.features->size());
      for (std::size_t k = 0; k < lf.features->size(); ++k) {
        if (!lf.has_world[k]) continue;
        ProjectedCandidate c;
        c.world = lf.world[k];
        c.descriptor = lf.features->descriptors.ptr(static_cast<int>(k));
        c.level = lf.features->keypoints[k].octave;
        c.angle = lf.features->keypoints[k].angle;
        c.id = static_cast<int>(k);
        candidates.push_back(c);
      }
      ProjectionSearchOptions search;
      search.radius = radius;
      search.level_window = 1;
      search.check_orientation = true;
      search.baseline = baseline;
      std::vector<char> taken(f.size(), 0);
      const std::vector<std::pair<int, int>> pairs = SearchByProjection(candidates, pose, f, info.camera, pyramid, search, taken);
      if (pairs.size() < 20 && radius < 14.0) continue;
      std::vector<int> keypoints;
      std::vector<Eigen::Vector3d> world;
      std::vector<int> sources;
      for (const auto& [ci, k] : pairs) {
        keypoints.push_back(k);
        world.push_back(candidates[ci].world);
        sources.push_back(candidates[ci].id);
      }
      if (keypoints.size() < 10) return 0;
      // Optimise over all the matches, then keep the inliers.
      Eigen::Isometry3d candidate_pose = pose;
      const PoseOnlyReport report = OptimiseMatches(f, keypoints, world, candidate_pose);
      if (report.inliers < 10) return 0;
      pose = candidate_pose;
      for (std::size_t i = 0; i < keypoints.size(); ++i) {
        if (!report.inlier[i]) continue;
        const int k = keypoints[i];
        matched[k] = 1;
        match_world[k] = world[i];
        match_point[k] = lf.point_ids[sources[i]];
      }
      return report.inliers;
    }
    return 0;
  }

  // Matches by descriptor against a keyframe view, then PnP-RANSAC.
  bool TrackAgainstKeyframe(const FrameFeatures& f, const std::shared_ptr<const FrameFeatures>& kf_features,
                            const std::vector<int>& kf_points, Eigen::Isometry3d& pose, std::vector<int>& match_point,
                            std::vector<Eigen::Vector3d>& match_world, std::vector<char>& matched) {
    if (!map || !kf_features) return false;
    const std::vector<std::pair<int, int>> pairs = MatchByDescriptor(*kf_features, f, 0.75, 100, true);
    std::vector<Eigen::Vector3d> world;
    std::vector<Eigen::Vector2d> pixels;
    std::vector<int> keypoints, ids;
    for (const auto& [a, b] : pairs) {
      const int id = kf_points[a];
      if (id < 0) continue;
      auto it = map->index_of.find(id);
      if (it == map->index_of.end()) continue;
      world.push_back(map->points[it->second].position);
      pixels.push_back(f.pixels[b]);
      keypoints.push_back(b);
      ids.push_back(id);
    }
    if (world.size() < 15) return false;
    PnpOptions pnp;
    pnp.seed = options.seed;
    pnp.max_reprojection_px = 4.0;
    pnp.min_inliers = 12;
    const auto solved = SolvePnpRansac(world, pixels, info.camera, pnp);
    if (!solved) return false;
    Eigen::Isometry3d candidate = solved->camera_from_world;
    const PoseOnlyReport report = OptimiseMatches(f, keypoints, world, candidate);
    if (report.inliers < 15) return false;
    pose = candidate;
    for (std::size_t i = 0; i < keypoints.size(); ++i) {
      if (!report.inlier[i]) continue;
      matched[keypoints[i]] = 1;
      match_world[keypoints[i]] = world[i];
      match_point[keypoints[i]] = ids[i];
    }
    return true;
  }

  // Projects the local map into the frame, adds matches and optimises. Returns the inliers
  // that are map points.
  int TrackLocalMap(const FrameFeatures& f, int frame_index, Eigen::Isometry3d& pose, std::vector<int>& match_point,
                    std::vector<Eigen::Vector3d>& match_world, std::vector<char>& matched) {
    if (map) {
      std::vector<char> already(map->points.size(), 0);
      for (std::size_t k = 0; k < f.size(); ++k) {
        if (matched[k] && match_point[k] >= 0) {
          auto it = map->index_of.find(match_point[k]);
          if (it != map->index_of.end()) already[it->second] = 1;
        }
      }
      std::vector<ProjectedCandidate> candidates;
      candidates.reserve(map->points.size());
      const Eigen::Vector3d center = pose.inverse().translation();
      for (std::size_t i = 0; i < map->points.size(); ++i) {
        const TrackPoint& p = map->points[i];
        if (already[i]) continue;
        const Eigen::Vector3d pc = pose * p.position;
        if (pc.z() <= 0.05) continue;
        const Eigen::Vector2d uv = info.camera.Project(pc);
        if (uv.x() < f.min_u || uv.x() >= f.max_u || uv.y() < f.min_v || uv.y() >= f.max_v) continue;
        const Eigen::Vector3d ray = p.position - center;
        const double distance = ray.norm();
        if (distance < 0.8 * p.min_distance || distance > 1.2 * p.max_distance) continue;
        const double view_cos = ray.dot(p.normal) / distance;
        if (view_cos < 0.5) continue;
        ++visible[p.id];
        ProjectedCandidate c;
        c.world = p.position;
        c.descriptor = p.descriptor.data();
        c.level = PredictLevel(distance, p.max_distance, pyramid);
        c.view_cos = view_cos;
        c.id = p.id;
        candidates.push_back(c);
      }
      ProjectionSearchOptions search;
      search.radius = wide_search ? 10.0 : frame_index - last_relocalisation_frame < 2 ? 5.0 : 3.0;
      search.scale_by_view = true;
      search.level_window = 1;
      search.ratio = 0.8;
      search.baseline = baseline;
      // Keypoints matched to map points are taken; those matched only to the previous frame's
      // back-projected points may still be claimed by a map point.
      std::vector<char> taken(f.size(), 0);
      for (std::size_t k = 0; k < f.size(); ++k) taken[k] = matched[k] && match_point[k] >= 0;
      const auto pairs = SearchByProjection(candidates, pose, f, info.camera, pyramid, search, taken);
      for (const auto& [ci, k] : pairs) {
        matched[k] = 1;
        match_world[k] = candidates[ci].world;
        match_point[k] = candidates[ci].id;
      }
    }
    std::vector<int> keypoints;
    std::vector<Eigen::Vector3d> world;
    for (std::size_t k = 0; k < f.size(); ++k) {
      if (matched[k]) keypoints.push_back(static_cast<int>(k)), world.push_back(match_world[k]);
    }
    if (keypoints.size() < 10) return 0;
    Eigen::Isometry3d candidate = pose;
    const PoseOnlyReport report = OptimiseMatches(f, keypoints, world, candidate);
    int map_inliers = 0;
    for (std::size_t i = 0; i < keypoints.size(); ++i) {
      const int k = keypoints[i];
      if (!report.inlier[i]) {
        matched[k] = 0;
        match_point[k] = -1;
        continue;
      }
      if (match_point[k] >= 0) {
        ++map_inliers;
        ++found[match_point[k]];
      }
    }
    if (report.inliers >= 10) pose = candidate;
    return map_inliers;
  }

  bool NeedKeyframe(const FrameFeatures& f, int frame_index, int map_inliers, const std::vector<char>& matched,
                    const std::vector<int>& match_point, bool waiting) const {
    if (waiting) return false;
    if (frame_index - last_relocalisation_frame < max_frames && map && map->map_keyframes > max_frames) return false;
    const int keyframes = map ? map->map_keyframes : 0;
    const int min_obs = keyframes <= 2 ? 2 : 3;
    int reference_matches = 0;
    if (map) {
      for (int id : map->reference_points) {
        if (id < 0) continue;
        auto it = map->index_of.find(id);
        if (it != map->index_of.end() && map->points[it->second].observations >= min_obs) ++reference_matches;
      }
    }
    int tracked_close = 0, untracked_close = 0;
    for (std::size_t k = 0; k < f.size(); ++k) {
      if (f.depth[k] > 0 && f.depth[k] < close_depth) {
        if (matched[k] && match_point[k] >= 0) ++tracked_close;
        else ++untracked_close;
      }
    }
    const bool need_close = tracked_close < 100 && untracked_close > 70;
    const double ratio = keyframes < 2 ? 0.4 : options.keyframe_reference_ratio;
    // ORB-SLAM's condition 2 (tracking weaker than the reference keyframe's, or close points
    // untracked), or a keyframe due after max_frames (the option's "at least one a second").
    // ORB-SLAM's condition 1 (due, mapper idle, or tracking weak) always holds here: the mapper
    // queues keyframes, and a waiting tracker made none (above).
    const bool due = frame_index - last_keyframe_frame >= max_frames;
    return (map_inliers < ratio * reference_matches || need_close || due) && map_inliers > 15;
  }
};

Tracker::Tracker(const SequenceInfo& info, const TrackerOptions& options) {
  options.Check();
  impl_ = std::make_unique<Impl>(info, options);
}
Tracker::~Tracker() = default;

void Tracker::StartInMap(std::shared_ptr<const LocalMapSnapshot> whole_map, int next_keyframe_id) {
  Impl& s = *impl_;
  s.map = std::move(whole_map);
  s.state = TrackState::kLost;
  s.next_keyframe_id = next_keyframe_id;
  s.last_keyframe_id = next_keyframe_id - 1;  // the map's newest: nothing of this run is pending
}

void Tracker::SetLocalMap(std::shared_ptr<const LocalMapSnapshot> snapshot) {
  Impl& s = *impl_;
  s.map = std::move(snapshot);
  // The previous frame was this keyframe: its keypoints now have map points.
  if (s.last && s.last_keyframe_frame == s.last->frame_index && s.map->reference_keyframe == s.last_keyframe_id) {
    LastFrame& lf = *s.last;
    for (std::size_t k = 0; k < lf.point_ids.size() && k < s.map->reference_points.size(); ++k) {
      const int id = s.map->reference_points[k];
      if (id < 0) continue;
      auto it = s.map->index_of.find(id);
      if (it == s.map->index_of.end()) continue;
      lf.point_ids[k] = id;
      lf.world[k] = s.map->points[it->second].position;
      lf.has_world[k] = 1;
    }
  }
}
bool Tracker::WaitingForMap() const {
  return impl_->last_keyframe_id >= 0 && (!impl_->map || impl_->map->reference_keyframe < impl_->last_keyframe_id);
}
const ScalePyramid& Tracker::pyramid() const { return impl_->pyramid; }
const ObservationModel& Tracker::observation_model() const { return impl_->model; }
double Tracker::close_depth() const { return impl_->close_depth; }

TrackResult Tracker::Track(const InputFrame& frame, std::optional<KeyframeMessage>* keyframe) {
  Impl& s = *impl_;
  const auto start = std::chrono::steady_clock::now();
  TrackResult result;
  result.frame_index = frame.index;
  result.timestamp = frame.timestamp;
  if (keyframe) keyframe->reset();
  const std::shared_ptr<const FrameFeatures> features = s.Extract(frame);
  const FrameFeatures& f = *features;
  result.features = static_cast<int>(f.size());
  for (float z : f.depth) result.with_depth += z > 0;
  std::vector<int> match_point(f.size(), -1);
  std::vector<Eigen::Vector3d> match_world(f.size(), Eigen::Vector3d::Zero());
  std::vector<char> matched(f.size(), 0);
  Eigen::Isometry3d pose = s.last ? s.last->camera_from_world : Eigen::Isometry3d::Identity();
  bool make_keyframe = false;
  int map_inliers = 0;

  if (s.state == TrackState::kNotInitialised) {
    int with_depth = 0;
    for (float z : f.depth) with_depth += z > 0;
    if (with_depth >= 100) {
      s.state = TrackState::kOk;
      make_keyframe = true;
      pose = Eigen::Isometry3d::Identity();
    }
  } else {
    bool ok = false;
    if (s.state == TrackState::kOk) {
      Eigen::Isometry3d predicted = s.has_velocity ? Eigen::Isometry3d(s.velocity * s.last->camera_from_world) : s.last->camera_from_world;
      // Without a velocity (the first frames) the reference keyframe is matched by descriptor
      // first, as ORB-SLAM's TrackReferenceKeyFrame; otherwise the motion model.
      if (s.has_velocity) {
        const int last_inliers = s.TrackLastFrame(f, predicted, match_point, match_world, matched);
        ok = last_inliers >= 20;
        if (ok) pose = predicted;
      }
      if (!ok && s.map) {
        std::fill(matched.begin(), matched.end(), 0);
        std::fill(match_point.begin(), match_point.end(), -1);
        ok = s.TrackAgainstKeyframe(f, s.map->reference_features, s.map->reference_points, pose, match_point, match_world, matched);
      }
    }
    if (!ok && s.map && s.state == TrackState::kLost && s.has_velocity && frame.index - s.lost_since <= 15) {
      // Recently lost: the motion model keeps predicting; search the local map around the
      // prediction with a wide window.
      std::fill(matched.begin(), matched.end(), 0);
      std::fill(match_point.begin(), match_point.end(), -1);
      Eigen::Isometry3d predicted = s.velocity * s.last->camera_from_world;
      s.wide_search = true;
      const int inliers = s.TrackLocalMap(f, frame.index, predicted, match_point, match_world, matched);
      s.wide_search = false;
      if (inliers >= s.options.min_tracked_inliers) {
        ok = true;
        pose = predicted;
        result.relocalised = true;
      }
    }
    if (!ok && s.map) {
      // Relocalisation against the local keyframes, newest first.
      for (const auto& view : s.map->keyframes) {
        std::fill(matched.begin(), matched.end(), 0);
        std::fill(match_point.begin(), match_point.end(), -1);
        Eigen::Isometry3d candidate = view.camera_from_world;
        if (!s.TrackAgainstKeyframe(f, view.features, view.points, candidate, match_point, match_world, matched)) continue;
        const int inliers = s.TrackLocalMap(f, frame.index, candidate, match_point, match_world, matched);
        if (inliers >= 50) {
          ok = true;
          pose = candidate;
          s.last_relocalisation_frame = frame.index;
          s.reference_keyframe = view.id;
          result.relocalised = s.state == TrackState::kLost;
          break;
        }
      }
    }
    if (ok) {
      map_inliers = s.TrackLocalMap(f, frame.index, pose, match_point, match_world, matched);
      int all_inliers = 0;
      for (char m : matched) all_inliers += m;
      // While the mapper has not yet answered the newest keyframe, the previous frame's
      // back-projected points carry the pose (visual odometry until the map catches up).
      const bool map_behind = WaitingForMap();
      ok = map_inliers >= s.options.min_tracked_inliers || (map_behind && all_inliers >= s.options.min_tracked_inliers) ||
           (s.map && s.map->map_points < 2 * s.options.min_tracked_inliers && map_inliers >= 10);
    }
    if (ok) {
      s.state = TrackState::kOk;
      make_keyframe = s.NeedKeyframe(f, frame.index, map_inliers, matched, match_point, WaitingForMap());
    } else {
      if (s.state != TrackState::kLost) s.lost_since = frame.index;
      s.state = TrackState::kLost;
      // The motion model carries the pose through a short loss (a car, a walking visitor).
      if (s.last && s.has_velocity && frame.index - s.lost_since <= 15) {
        s.last->camera_from_world = s.velocity * s.last->camera_from_world;
        std::fill(s.last->has_world.begin(), s.last->has_world.end(), 0);
      } else {
        s.has_velocity = false;
      }
      pose = s.last ? s.last->camera_from_world : Eigen::Isometry3d::Identity();
    }
  }

  int matches = 0;
  for (char m : matched) matches += m;
  result.matches = matches;
  result.inliers = map_inliers;
  result.state = s.state;
  result.camera_from_world = pose;

  if (s.state == TrackState::kOk) {
    if (s.last) {
      s.velocity = pose * s.last->camera_from_world.inverse();
      s.has_velocity = true;
    }
    if (make_keyframe) {
      KeyframeMessage message;
      message.id = s.next_keyframe_id++;
      message.frame_index = frame.index;
      message.timestamp = frame.timestamp;
      message.features = features;
      auto images = std::make_shared<KeyframeImages>();
      images->color = frame.image;
      images->depth = frame.depth;
      images->right = frame.right;
      images->mask = frame.mask;
      message.images = images;
      message.camera_from_world = pose;
      message.points = match_point;
      message.visible.assign(s.visible.begin(), s.visible.end());
      message.found.assign(s.found.begin(), s.found.end());
      s.visible.clear();
      s.found.clear();
      s.last_keyframe_id = message.id;
      s.reference_keyframe = message.id;
      s.last_keyframe_frame = frame.index;
      result.keyframe = true;
      if (keyframe) *keyframe = std::move(message);
    }
    // The frame becomes the last frame: matched map points keep their ids; every keypoint
    // with depth gets a world position for the next frame's motion-model search.
    LastFrame lf;
    lf.frame_index = frame.index;
    lf.features = features;
    lf.camera_from_world = pose;
    lf.point_ids = match_point;
    lf.world.assign(f.size(), Eigen::Vector3d::Zero());
    lf.has_world.assign(f.size(), 0);
    const Eigen::Isometry3d world_from_camera = pose.inverse();
    for (std::size_t k = 0; k < f.size(); ++k) {
      if (matched[k]) {
        lf.world[k] = match_world[k];
        lf.has_world[k] = 1;
      } else if (f.depth[k] > 0 && f.depth[k] < s.close_depth) {
        lf.world[k] = world_from_camera * s.info.camera.Backproject(f.pixels[k].x(), f.pixels[k].y(), f.depth[k]);
        lf.has_world[k] = 1;
      }
    }
    s.last = std::move(lf);
  }
  result.reference_keyframe = s.reference_keyframe;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace vitrine::slam
