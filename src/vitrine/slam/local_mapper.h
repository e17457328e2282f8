#pragma once
// The local-mapping thread's work, one keyframe at a time: the keyframe's observations
// join the map, new points come from its depth (RGB-D or stereo), duplicates in the
// neighbouring keyframes are fused, a local bundle adjustment refines the keyframe, its
// covisible keyframes and their points, weak recent points are culled, and a snapshot of
// the new local map is returned for the tracker. Owns the Map.
#include <memory>

#include "vitrine/slam/map.h"
#include "vitrine/slam/matching.h"
#include "vitrine/slam/sequence.h"

namespace vitrine::slam {

struct LocalMapperOptions {
  int ba_keyframes = 10;        // keyframes optimised in the local BA (the new one and its best covisible)
  int ba_iterations = 10;
  int snapshot_keyframes = 30;  // keyframes whose points go to the tracker's local map
  int min_new_points = 100;     // new points from depth per keyframe, nearest first, beyond all close ones
  int fuse_neighbours = 10;
  void Check() const;
};

struct MapperStats {
  int keyframes = 0, points = 0;
  int points_created = 0, points_culled = 0, points_fused = 0;
  double ba_seconds = 0, total_seconds = 0;
};

class LocalMapper {
 public:
  // `model`: the tracker's observation model (its pyramid is copied); `close_depth` in metres.
  LocalMapper(const SequenceInfo& info, const LocalMapperOptions& options, const ObservationModel& model, double close_depth);
  ~LocalMapper();
  LocalMapper(const LocalMapper&) = delete;
  LocalMapper& operator=(const LocalMapper&) = delete;

  std::shared_ptr<const LocalMapSnapshot> Process(const KeyframeMessage& message);
  // Continues a reloaded map (before any Process); returns a snapshot of all of it.
  std::shared_ptr<const LocalMapSnapshot> Adopt(Map map);
  const Map& map() const;
  const MapperStats& stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine::slam
