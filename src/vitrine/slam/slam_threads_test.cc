// SlamSystem with its threads (tracker on the caller's thread, local mapper and dense mapper
// on their own), written to be run under ThreadSanitizer (scripts/tsan) as well as in the
// normal suite: a threaded RGB-D run with dense mapping that keeps every frame and keyframe,
// a system destroyed mid-sequence without Finish while its threads still have work, one
// destroyed before any frame, and a mapper fed many keyframes quickly through one-slot
// queues (the hand-over must neither drop nor duplicate a keyframe).
#include <gtest/gtest.h>

#include <iostream>
#include <stdexcept>
#include <vector>

#include "vitrine/slam/slam_system.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

// A short RGB-D orbit through the rich-texture gallery (synth layout), loaded into memory.
struct RgbdSequence {
  SequenceInfo info;
  std::vector<InputFrame> frames;
};

RgbdSequence RenderRgbd(int frames, bool person, double fps = 30) {
  vitrine::testing::TempDir dir("vitrine_slam_threads");
  synth::SequenceOptions options;
  options.frames = frames;
  options.fps = fps;
  options.width = 256;
  options.height = 192;
  options.focal = 0.8 * options.width;
  options.trajectory = synth::TrajectoryKind::kOrbit;
  options.person = person;
  options.seed = 3;
  options.render.shadows = false;
  synth::SceneOptions scene;
  scene.kind = synth::SceneKind::kGallery;
  scene.texture = synth::TextureMode::kRich;
  scene.seed = 5;
  synth::WriteSequence(dir.path(), synth::MakeScene(scene), options);
  SequenceOptions input;
  input.kind = DatasetKind::kSynth;
  input.mode = SensorMode::kRgbd;
  input.path = dir.path();
  auto sequence = OpenSequence(input);
  RgbdSequence out;
  out.info = sequence->info();
  while (auto f = sequence->Next()) out.frames.push_back(std::move(*f));
  return out;
}

SlamOptions Threaded() {
  SlamOptions o;
  o.deterministic = false;
  o.dense_enabled = true;
  return o;
}

// Options that make a keyframe whenever the mapper has answered the previous one (and the
// reference keyframe's points are not all tracked), through queues of one slot: the mapper and
// the dense thread are kept as busy as the tracker can make them.
SlamOptions Flooding() {
  SlamOptions o = Threaded();
  o.tracker.keyframe_reference_ratio = 0.99;
  o.keyframe_queue = 1;
  o.dense_queue = 1;
  return o;
}

int KeyframeRecords(const std::vector<FrameRecord>& records) {
  int n = 0;
  for (const FrameRecord& r : records) n += r.keyframe;
  return n;
}

TEST(SlamThreads, ThreadedRgbdWithDenseMappingKeepsEveryFrameAndKeyframe) {
  // A walking person too: its masks travel with the keyframes to the dense thread.
  const RgbdSequence in = RenderRgbd(30, true);
  ASSERT_EQ(in.frames.size(), 30u);
  SlamSystem system(in.info, Threaded());
  for (std::size_t i = 0; i < in.frames.size(); ++i) {
    const FrameRecord& r = system.AddFrame(in.frames[i]);
    EXPECT_EQ(r.frame_index, in.frames[i].index) << "frame " << i;
  }
  system.Finish();
  system.Finish();  // idempotent
  EXPECT_THROW(system.AddFrame(in.frames[0]), std::logic_error);

  const std::vector<FrameRecord>& records = system.frames();
  ASSERT_EQ(records.size(), in.frames.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(records[i].frame_index, in.frames[i].index) << "frame " << i;
    EXPECT_EQ(records[i].timestamp, in.frames[i].timestamp) << "frame " << i;
  }
  const SlamSummary summary = system.Summary();
  EXPECT_EQ(summary.frames, 30);
  EXPECT_GE(summary.tracked, 20);
  const Trajectory trajectory = system.FrameTrajectory();
  EXPECT_GE(trajectory.size(), 20u);
  // Every keyframe the tracker made reached the map and, through the mapper, the dense thread.
  EXPECT_GE(summary.keyframes, 2);
  EXPECT_EQ(summary.keyframes, KeyframeRecords(records));
  EXPECT_EQ(system.KeyframeTrajectory().size(), static_cast<std::size_t>(summary.keyframes));
  EXPECT_EQ(summary.dense_keyframes, summary.keyframes);
  EXPECT_GT(system.DenseGlobalCloud().size(), 1000u);
}

TEST(SlamThreads, MapperFedManyKeyframesQuicklyLosesNone) {
  // The same orbit at 3 frames/s (ten times the motion per frame) with keyframes whenever the
  // mapper has answered the last one. Measured (under ThreadSanitizer, 2 loaded cores): 11
  // keyframes in 30 frames, every frame tracked; at 30 frames/s with the default options the
  // orbit makes 2. (The tracker makes no keyframe while it waits for the mapper's answer, so
  // the keyframe queue holds at most one; the dense queue behind the mapper fills.)
  const RgbdSequence in = RenderRgbd(30, false, 3);
  SlamSystem system(in.info, Flooding());
  for (const InputFrame& f : in.frames) system.AddFrame(f);
  system.Finish();
  const SlamSummary summary = system.Summary();
  const int made = KeyframeRecords(system.frames());
  std::cout << "many keyframes: " << made << " keyframes, tracked " << summary.tracked << "/" << summary.frames
            << ", dense " << summary.dense_keyframes << "\n";
  EXPECT_GE(made, 6);
  EXPECT_EQ(summary.keyframes, made);
  EXPECT_EQ(summary.dense_keyframes, made);
  EXPECT_GE(system.FrameTrajectory().size(), 20u);
}

TEST(SlamThreads, DestroyedMidSequenceWithoutFinishStopsItsThreads) {
  const RgbdSequence in = RenderRgbd(20, false, 3);
  for (int stop_after : {1, 5, 12}) {
    SCOPED_TRACE(stop_after);
    // Leaving the scope mid-sequence, with keyframes still queued for the mapper and the
    // dense thread: the destructor stops and joins both (a hang or a race fails the test).
    SlamSystem system(in.info, Flooding());
    for (int i = 0; i < stop_after; ++i) system.AddFrame(in.frames[static_cast<std::size_t>(i)]);
    EXPECT_EQ(system.frames().size(), static_cast<std::size_t>(stop_after));
  }
  // And one that never saw a frame.
  SlamSystem idle(in.info, Threaded());
  EXPECT_TRUE(idle.frames().empty());
}

}  // namespace
}  // namespace vitrine::slam
