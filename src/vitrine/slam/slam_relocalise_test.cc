// Relocalising in a reloaded map (`vitrine slam --map`): a second run over the later part of
// a walk starts in the first run's map, finds itself in it at the first frame, and reports
// poses in that map's frame; a map from another camera is refused naming the file.
#include <gtest/gtest.h>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/slam/map_io.h"
#include "vitrine/slam/slam_run.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

class Relocalise : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("vitrine_slam_reloc");
    synth::SequenceOptions so;
    so.frames = 40;
    so.width = 320;
    so.height = 240;
    so.focal = 260;
    so.fps = 10;
    so.trajectory = synth::TrajectoryKind::kOrbit;
    so.render.shadows = false;
    synth::SceneOptions scene;
    scene.seed = 5;
    synth::WriteSequence(dir_->path() / "seq", synth::MakeScene(scene), so);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static SlamRunOptions Options(const fs::path& out, int first, int count) {
    SlamRunOptions o;
    o.sequence.kind = DatasetKind::kSynth;
    o.sequence.mode = SensorMode::kRgbd;
    o.sequence.path = dir_->path() / "seq";
    o.sequence.first_frame = first;
    o.sequence.max_frames = count;
    o.slam.deterministic = true;
    o.slam.dense_enabled = false;
    o.slam.tracker.max_frames_between_keyframes = 4;
    o.output = out;
    o.progress = false;
    return o;
  }
  static testing::TempDir* dir_;
};
testing::TempDir* Relocalise::dir_ = nullptr;

TEST_F(Relocalise, SecondRunFindsItselfInTheFirstRunsMap) {
  const fs::path first_out = dir_->path() / "first";
  const SlamRunResult first = RunSlam(Options(first_out, 0, 30));
  ASSERT_EQ(first.summary.lost, 0);
  ASSERT_TRUE(fs::exists(first_out / "map.vslam"));

  SlamRunOptions second_options = Options(dir_->path() / "second", 20, 20);
  second_options.map = first_out / "map.vslam";
  const SlamRunResult second = RunSlam(second_options);
  EXPECT_GE(second.summary.relocalisations, 1);
  EXPECT_GE(second.summary.tracked, 18);
  // Frame 20 of the walk, as the first run placed it and as the second run found it in the
  // reloaded map: the same pose (the map's frame, not a new one at identity).
  ASSERT_GE(first.trajectory.size(), 21u);
  ASSERT_FALSE(second.trajectory.empty());
  const Eigen::Isometry3d a = first.trajectory[20].world_from_camera;
  const Eigen::Isometry3d b = second.trajectory.front().world_from_camera;
  EXPECT_NEAR(first.trajectory[20].timestamp, second.trajectory.front().timestamp, 1e-6);
  EXPECT_LT((a.translation() - b.translation()).norm(), 0.03);
  EXPECT_LT(Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle(), 2.0 * M_PI / 180);
  // A new map would start at the identity: the first run's frame 20 is far from it.
  EXPECT_GT(a.translation().norm() + Eigen::AngleAxisd(a.linear()).angle(), 0.1);
  // The second run continued the first run's map (a new map would start with a keyframe at
  // the second run's first frame, 2 s in): its map file still holds the first keyframe, at 0 s.
  EXPECT_GE(second.summary.keyframes, first.summary.keyframes);
  const LoadedMap continued = ReadMap(dir_->path() / "second" / "map.vslam");
  ASSERT_TRUE(continued.map.keyframes().count(0));
  EXPECT_NEAR(continued.map.keyframes().at(0).timestamp, 0.0, 1e-9);
  EXPECT_EQ(continued.map.keyframes().size(), static_cast<std::size_t>(second.summary.keyframes));
}

TEST_F(Relocalise, MapOfAnotherCameraIsRefusedNamingIt) {
  const fs::path first_out = dir_->path() / "for_refusal";
  RunSlam(Options(first_out, 0, 8));
  SlamRunOptions other = Options(dir_->path() / "refused", 0, 8);
  other.map = first_out / "map.vslam";
  other.slam.tracker.features.levels = 6;  // another pyramid than the map's
  try {
    RunSlam(other);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("map.vslam"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("levels"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir_->path() / "refused" / "trajectory.txt"));
}

}  // namespace
}  // namespace vitrine::slam
