#include "vitrine/twin/twin_run.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::twin {
namespace {

TwinRunOptions SmallSyntheticRun(const fs::path& out) {
  TwinRunOptions o;
  o.source = "synth";
  o.synth.camera.width = 320;
  o.synth.camera.height = 240;
  o.synth.camera.supersample = 1;
  o.synth.duration_s = 30;
  o.synth.frame_interval_s = 10;
  o.annotate_every = 2;
  o.output = out;
  return o;
}

TEST(RunTwin, SyntheticOfficeWritesTheTwinAndItsReports) {
  const testing::TempDir dir;
  const TwinRunSummary s = RunTwin(SmallSyntheticRun(dir.path()));
  EXPECT_EQ(s.frames, 4);  // t = 0, 10, 20, 30 s
  EXPECT_GT(s.observations, 4 * 8);
  EXPECT_GT(s.changes_published, 8);
  EXPECT_NE(s.text.find("Twin vs. the simulated office"), std::string::npos);
  for (const char* f : {"changes.jsonl", "twin.json", "summary.md", "annotated.png", "floor_plan.png", "occupancy.png",
                        "last_observations.json", "floor_camera.json", "frames/frame_000000.jpg", "frames/frame_000002.jpg"}) {
    EXPECT_TRUE(fs::exists(dir.path() / f)) << f;
  }
  std::ifstream twin(dir.path() / "twin.json");
  const nlohmann::json j = nlohmann::json::parse(twin);
  EXPECT_FALSE(j.empty());
  // The same run gives the same twin.
  const testing::TempDir again;
  RunTwin(SmallSyntheticRun(again.path()));
  std::ifstream first(dir.path() / "twin.json"), second(again.path() / "twin.json");
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(first), {}), std::string(std::istreambuf_iterator<char>(second), {}));
}

TEST(RunTwin, EveryNthFrameWithTheTrackerIsReproducible) {
  TwinRunOptions o = SmallSyntheticRun({});
  o.synth.duration_s = 1;
  o.synth.frame_interval_s = 0.1;  // 11 frames
  o.annotate_every = 0;
  o.schedule.detect_every = 4;
  const TwinRunSummary a = RunTwin(o), b = RunTwin(o);
  EXPECT_EQ(a.frames, 11);
  EXPECT_EQ(a.detector_runs, 3);  // frames 0, 4, 8
  EXPECT_EQ(a.detections_applied, 3);
  EXPECT_GT(a.observations, 11 * 8);  // the tracker carries the boxes to every frame
  EXPECT_EQ(a.observations, b.observations);
  EXPECT_EQ(a.changes_published, b.changes_published);
  EXPECT_EQ(a.identity_switches, b.identity_switches);
  EXPECT_NE(a.text.find("identity switches"), std::string::npos);
  o.tracker = "none";
  const TwinRunSummary c = RunTwin(o);
  EXPECT_LT(c.observations, a.observations / 2);  // only the detection frames
}

TEST(RunTwin, PublishesEveryChangeAndStopsWhenAsked) {
  // A server runs the loop without an output folder: changes reach its sink and are not kept, and
  // the run ends when the server stops.
  struct Counting final : TwinSink {
    int changes = 0, batches = 0;
    void Publish(const std::vector<TwinChange>& c, double) override { changes += static_cast<int>(c.size()), batches++; }
  } sink;
  TwinRunOptions o = SmallSyntheticRun("");
  o.output.clear();
  o.publish = &sink;
  const TwinRunSummary all = RunTwin(o);
  EXPECT_GT(sink.changes, 0);
  EXPECT_EQ(sink.changes, all.changes_published);
  int checks = 0;
  o.should_stop = [&checks] { return ++checks > 2; };
  Counting second;
  o.publish = &second;
  const TwinRunSummary stopped = RunTwin(o);
  EXPECT_EQ(stopped.frames, 2);
  EXPECT_LT(stopped.frames, all.frames);
  EXPECT_EQ(second.changes, stopped.changes_published);
}

TEST(RunTwin, BadOptionsAndSourcesAreClearErrors) {
  TwinRunOptions o = SmallSyntheticRun({});
  o.detector = "oracle";
  EXPECT_THROW(RunTwin(o), OptionsError);
  o = SmallSyntheticRun({});
  o.source.clear();
  EXPECT_THROW(RunTwin(o), OptionsError);
  o = SmallSyntheticRun({});
  o.periods = std::array<double, 3>{1, 0, 3};
  EXPECT_THROW(RunTwin(o), OptionsError);
  // Exact boxes exist only for the synthetic office.
  const testing::TempDir dir;
  cv::imwrite((dir.path() / "frame.png").string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(90, 120, 150)));
  o = SmallSyntheticRun({});
  o.source = dir.path().string();
  o.detector = "truth";
  EXPECT_THROW(RunTwin(o), OptionsError);
  o.source = (dir.path() / "missing.mp4").string();
  EXPECT_THROW(RunTwin(o), InputError);
}

}  // namespace
}  // namespace vitrine::twin
