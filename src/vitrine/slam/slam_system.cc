#include "vitrine/slam/slam_system.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <thread>
#include <unordered_map>

#include "vitrine/cloud/backproject.h"
#include "vitrine/core/bounded_queue.h"
#include "vitrine/core/error.h"

namespace vitrine::slam {

void SlamOptions::Check() const {
  tracker.Check();
  mapper.Check();
  if (dense_enabled) dense.Check();
  ProblemList problems("SLAM options");
  problems.Require(keyframe_queue >= 1 && dense_queue >= 1, "queue lengths must be at least 1");
  problems.ThrowIfAny();
}

struct SlamSystem::Impl {
  SequenceInfo info;
  SlamOptions options;
  Tracker tracker;
  LocalMapper mapper;
  std::unique_ptr<DenseMapper> dense;
  std::vector<FrameRecord> records;
  std::unordered_map<int, Eigen::Isometry3d> keyframe_pose;  // tracker's view: newest known pose per keyframe
  // Threads (not in deterministic mode).
  BoundedQueue<KeyframeMessage> keyframes;
  BoundedQueue<DenseKeyframe> dense_frames;
  Mailbox<std::shared_ptr<const LocalMapSnapshot>> snapshots;
  std::thread mapper_thread, dense_thread;
  std::exception_ptr mapper_error, dense_error;
  std::atomic<bool> mapper_failed{false};  // set (release) after mapper_error is written
  bool finished = false;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  double wall_seconds = 0;

  Impl(const SequenceInfo& i, const SlamOptions& o)
      : info(i),
        options(o),
        tracker(i, o.tracker),
        mapper(i, o.mapper, tracker.observation_model(), tracker.close_depth()),
        keyframes(static_cast<std::size_t>(o.keyframe_queue)),
        dense_frames(static_cast<std::size_t>(o.dense_queue)) {
    if (o.dense_enabled) dense = std::make_unique<DenseMapper>(i, o.dense);
  }

  DenseKeyframe ToDense(const std::shared_ptr<const LocalMapSnapshot>& snapshot, const KeyframeMessage& message) {
    return {message.id, snapshot->reference_pose.inverse(), message.images};
  }

  void StartThreads() {
    mapper_thread = std::thread([this] {
      try {
        while (auto message = keyframes.Pop()) {
          auto snapshot = mapper.Process(*message);
          snapshots.Put(snapshot);
          if (dense) dense_frames.Push(ToDense(snapshot, *message));
        }
      } catch (...) {
        mapper_error = std::current_exception();
        mapper_failed.store(true, std::memory_order_release);
      }
      // Whatever ended the loop: nobody waits on the mapper any more.
      keyframes.Close();
      snapshots.Close();
      dense_frames.Close();
    });
    if (dense) {
      dense_thread = std::thread([this] {
        try {
          while (auto frame = dense_frames.Pop()) dense->Add(*frame);
        } catch (...) {
          dense_error = std::current_exception();
          // Keep draining so the mapper never blocks on a full queue.
          while (dense_frames.Pop()) {
          }
        }
      });
    }
  }

  void Receive(const std::shared_ptr<const LocalMapSnapshot>& snapshot) {
    tracker.SetLocalMap(snapshot);
    keyframe_pose[snapshot->reference_keyframe] = snapshot->reference_pose;
    for (const auto& view : snapshot->keyframes) keyframe_pose[view.id] = view.camera_from_world;
  }

  void Stop() {
    if (finished) return;
    finished = true;
    keyframes.Close();
    if (mapper_thread.joinable()) mapper_thread.join();
    dense_frames.Close();
    if (dense_thread.joinable()) dense_thread.join();
    wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
};

SlamSystem::SlamSystem(const SequenceInfo& info, const SlamOptions& options) {
  options.Check();
  impl_ = std::make_unique<Impl>(info, options);
  if (!options.deterministic) impl_->StartThreads();
}

SlamSystem::SlamSystem(const SequenceInfo& info, const SlamOptions& options, Map prior_map) {
  options.Check();
  impl_ = std::make_unique<Impl>(info, options);
  const int next_keyframe = prior_map.next_keyframe();
  auto snapshot = impl_->mapper.Adopt(std::move(prior_map));
  impl_->Receive(snapshot);
  impl_->tracker.StartInMap(snapshot, next_keyframe);
  if (!options.deterministic) impl_->StartThreads();
}

SlamSystem::~SlamSystem() {
  if (impl_) impl_->Stop();
}

const FrameRecord& SlamSystem::AddFrame(const InputFrame& frame) {
  Impl& s = *impl_;
  if (s.finished) throw std::logic_error("SlamSystem::AddFrame after Finish");
  if (s.mapper_failed.load(std::memory_order_acquire)) std::rethrow_exception(s.mapper_error);
  if (!s.options.deterministic) {
    if (auto snapshot = s.snapshots.Take()) s.Receive(*snapshot);
    // The tracker runs ahead of the mapper only while it still tracks the map it has well:
    // when the last frame was lost or held few map points, it waits for the newest keyframe's
    // snapshot (a bounded lag, never a map it has driven out of).
    if (s.tracker.WaitingForMap() && !s.records.empty()) {
      const FrameRecord& last = s.records.back();
      if (last.state != TrackState::kOk || last.inliers < s.options.wait_for_map_below) {
        while (s.tracker.WaitingForMap()) {
          auto snapshot = s.snapshots.WaitTake();
          if (!snapshot) break;  // the mapper stopped (its error is rethrown below)
          s.Receive(*snapshot);
        }
        if (s.mapper_failed.load(std::memory_order_acquire)) std::rethrow_exception(s.mapper_error);
      }
    }
  }
  std::optional<KeyframeMessage> keyframe;
  const TrackResult result = s.tracker.Track(frame, &keyframe);
  // The pose relative to its reference keyframe as the tracker knew that keyframe when it
  // tracked the frame (before the mapper refines it): later corrections move both together.
  FrameRecord record;
  record.frame_index = result.frame_index;
  record.timestamp = result.timestamp;
  record.state = result.state;
  record.reference_keyframe = result.reference_keyframe;
  if (keyframe) {
    s.keyframe_pose[keyframe->id] = keyframe->camera_from_world;
  }
  if (result.reference_keyframe >= 0) {
    record.camera_from_reference = result.camera_from_world * s.keyframe_pose.at(result.reference_keyframe).inverse();
  }
  record.keyframe = result.keyframe;
  record.relocalised = result.relocalised;
  record.features = result.features;
  record.with_depth = result.with_depth;
  record.inliers = result.inliers;
  record.track_seconds = result.seconds;
  if (keyframe) {
    if (s.options.deterministic) {
      auto snapshot = s.mapper.Process(*keyframe);
      s.Receive(snapshot);
      if (s.dense) s.dense->Add(s.ToDense(snapshot, *keyframe));
    } else {
      if (!s.keyframes.Push(std::move(*keyframe)) && s.mapper_failed.load(std::memory_order_acquire)) {
        std::rethrow_exception(s.mapper_error);
      }
    }
  }
  s.records.push_back(record);
  return s.records.back();
}

void SlamSystem::Finish() {
  impl_->Stop();  // joins the threads: their errors are visible now
  if (impl_->mapper_error) std::rethrow_exception(impl_->mapper_error);
  if (impl_->dense_error) std::rethrow_exception(impl_->dense_error);
}

const std::vector<FrameRecord>& SlamSystem::frames() const { return impl_->records; }
const Map& SlamSystem::map() const { return impl_->mapper.map(); }
const MapperStats& SlamSystem::mapper_stats() const { return impl_->mapper.stats(); }

Trajectory SlamSystem::FrameTrajectory() const {
  const Map& map = impl_->mapper.map();
  Trajectory out;
  for (const FrameRecord& r : impl_->records) {
    if (r.reference_keyframe < 0) continue;
    auto it = map.keyframes().find(r.reference_keyframe);
    if (it == map.keyframes().end()) continue;
    const Eigen::Isometry3d camera_from_world = r.camera_from_reference * it->second.camera_from_world;
    out.push_back({r.timestamp, camera_from_world.inverse()});
  }
  return out;
}

Trajectory SlamSystem::KeyframeTrajectory() const {
  const Map& map = impl_->mapper.map();
  std::vector<const Keyframe*> kfs;
  for (const auto& [id, kf] : map.keyframes()) kfs.push_back(&kf);
  std::sort(kfs.begin(), kfs.end(), [](const Keyframe* a, const Keyframe* b) { return a->id < b->id; });
  Trajectory out;
  for (const Keyframe* kf : kfs) out.push_back({kf->timestamp, kf->camera_from_world.inverse()});
  return out;
}

cloud::PointCloud SlamSystem::DenseGlobalCloud() const {
  return impl_->dense ? impl_->dense->maps().global().ToPointCloud() : cloud::PointCloud{};
}
cloud::PointCloud SlamSystem::DenseLocalCloud() const {
  return impl_->dense ? impl_->dense->maps().local().ToPointCloud() : cloud::PointCloud{};
}

void SlamSystem::ForEachKeyframeDepth(const KeyframeDepthFn& fn) const {
  if (!impl_->dense) return;
  const Map& map = impl_->mapper.map();
  std::vector<const Keyframe*> kfs;
  for (const auto& [id, kf] : map.keyframes()) kfs.push_back(&kf);
  std::sort(kfs.begin(), kfs.end(), [](const Keyframe* a, const Keyframe* b) { return a->id < b->id; });
  for (const Keyframe* kf : kfs) {
    if (!kf->images) continue;
    cv::Mat depth, color, mask;
    impl_->dense->DepthOf(*kf->images, depth, color, mask);
    fn(kf->camera_from_world.inverse(), depth, color, mask);
  }
}

const PinholeCamera& SlamSystem::dense_camera() const { return impl_->info.camera; }

cloud::PointCloud SlamSystem::RefusedDenseCloud(bool local_resolution) const {
  if (!impl_->dense) return {};
  const auto& opts = impl_->options.dense.maps;
  cloud::VoxelMap voxels(local_resolution ? opts.local : opts.global);
  const PinholeCamera& camera = impl_->info.camera;
  const int stride = local_resolution ? opts.stride : opts.stride * opts.global_stride;
  cloud::BackprojectOptions backproject;
  backproject.min_depth = opts.min_depth;
  backproject.max_depth = opts.max_depth;
  backproject.stride = stride;
  cloud::PointCloud frame_points;
  ForEachKeyframeDepth([&](const Eigen::Isometry3d& world_from_camera, const cv::Mat& depth, const cv::Mat& color,
                           const cv::Mat& mask) {
    cloud::DepthToCloudInto(depth, color, camera, backproject, mask, world_from_camera, frame_points);
    voxels.Insert(frame_points.points, frame_points.colors);
    if (opts.carve_free_space) voxels.CarveFreeSpace(depth, camera, world_from_camera, mask, true);
  });
  return voxels.ToPointCloud();
}

SlamSummary SlamSystem::Summary() const {
  const Impl& s = *impl_;
  SlamSummary out;
  out.frames = static_cast<int>(s.records.size());
  std::vector<double> ms;
  for (const FrameRecord& r : s.records) {
    out.tracked += r.state == TrackState::kOk;
    out.lost += r.state == TrackState::kLost;
    out.relocalisations += r.relocalised;
    ms.push_back(r.track_seconds * 1e3);
  }
  if (!ms.empty()) {
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    out.track_ms_median = sorted[sorted.size() / 2];
    out.track_ms_max = sorted.back();
    double sum = 0;
    for (double m : ms) sum += m;
    out.track_ms_mean = sum / ms.size();
  }
  const MapperStats& m = s.mapper.stats();
  out.keyframes = m.keyframes;
  out.map_points = m.points;
  if (m.keyframes > 0) {
    out.mapper_ms_per_keyframe = m.total_seconds * 1e3 / m.keyframes;
    out.ba_ms_per_keyframe = m.ba_seconds * 1e3 / m.keyframes;
  }
  if (s.dense) {
    const DenseStats d = s.dense->stats();
    out.dense_keyframes = d.keyframes;
    if (d.keyframes > 0) out.dense_ms_per_keyframe = d.seconds * 1e3 / d.keyframes;
    out.dense_local_voxels = d.maps.local_voxels;
    out.dense_global_voxels = d.maps.global_voxels;
    out.dense_memory_bytes = d.maps.memory_bytes;
  }
  out.wall_seconds = s.wall_seconds;
  return out;
}

}  // namespace vitrine::slam
