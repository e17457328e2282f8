// The maps on a rendered walk-through (synth): a person walking by, not masked, must be
// carved away where later frames see the room behind them, and the static room must stay.
// Needs the synth module (not in every partial build).
#if defined(VITRINE_TEST_WITH_SYNTH)
#include <gtest/gtest.h>

#include <unordered_set>

#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"

namespace vitrine::cloud {
namespace {

// The cells of a cloud, and whether a point has one of them within a cell.
class CellSet {
 public:
  CellSet(const PointCloud& cloud, double cell) : inv_(1.0 / cell) {
    for (const auto& p : cloud.points) cells_.insert(Key(p, 0, 0, 0));
  }
  bool Near(const Eigen::Vector3f& p) const {
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          if (cells_.count(Key(p, dx, dy, dz))) return true;
        }
      }
    }
    return false;
  }

 private:
  std::uint64_t Key(const Eigen::Vector3f& p, int dx, int dy, int dz) const {
    auto c = [&](float v) { return static_cast<int>(std::floor(v * inv_)); };
    return PackCell(c(p.x()) + dx, c(p.y()) + dy, c(p.z()) + dz);
  }
  double inv_;
  std::unordered_set<std::uint64_t> cells_;
};

TEST(LocalGlobalMapScene, WalkingPersonIsCarvedAwayAndTheRoomStays) {
  const synth::Scene scene = synth::MakeScene({});
  synth::SequenceOptions seq;  // the demo's walk-through
  seq.frames = 24;
  seq.trajectory = synth::TrajectoryKind::kOrbit;
  seq.width = 320;
  seq.height = 240;
  seq.focal = 262.5;
  seq.fps = 4;
  const Trajectory trajectory = synth::MakeTrajectory(scene, seq);
  const PinholeCamera camera = synth::SequenceCamera(seq);
  LocalGlobalMapOptions options;
  options.local.voxel_size = 0.02;
  options.max_depth = 8.0;
  LocalGlobalMapOptions no_carving = options;
  no_carving.carve_free_space = false;
  LocalGlobalMap room(options), with_person(options), never_carved(no_carving);
  synth::SequenceOptions walking = seq;
  walking.person = true;
  int person_frames = 0;
  for (int i = 0; i < static_cast<int>(trajectory.size()); ++i) {
    const synth::SequenceFrame still = synth::RenderSequenceFrame(scene, seq, trajectory[i], i);
    const synth::SequenceFrame walk = synth::RenderSequenceFrame(scene, walking, trajectory[i], i);
    person_frames += cv::countNonZero(walk.mask) > 0;
    room.AddFrame(still.depth, still.rgb, camera, still.world_from_camera);
    with_person.AddFrame(walk.depth, walk.rgb, camera, walk.world_from_camera);
    never_carved.AddFrame(walk.depth, walk.rgb, camera, walk.world_from_camera);
  }
  ASSERT_GE(person_frames, 8);  // (10 of the 24)
  const PointCloud still_map = room.local().ToPointCloud();
  const CellSet still_cells(still_map, options.local.voxel_size);
  auto person_voxels = [&](const LocalGlobalMap& map) {
    std::size_t n = 0;
    for (const auto& p : map.local().ToPointCloud().points) n += !still_cells.Near(p);
    return n;
  };
  // Without carving the person leaves a trail of voxels; with it, almost none are left
  // (the demo prints how many voxels it removed).
  const std::size_t trail = person_voxels(never_carved), left = person_voxels(with_person);
  EXPECT_GT(trail, 1000u);
  EXPECT_LE(left * 100, trail) << left << " of " << trail << " person voxels left";
  // The room: nothing of it carved away, with or without the person.
  EXPECT_LE(room.stats().removed_free * 1000, still_map.size()) << room.stats().removed_free << " voxels of the still room removed";
  const CellSet person_cells(with_person.local().ToPointCloud(), options.local.voxel_size);
  std::size_t lost = 0;
  for (const auto& p : still_map.points) lost += !person_cells.Near(p);
  EXPECT_EQ(lost, 0u);
}

}  // namespace
}  // namespace vitrine::cloud
#endif
