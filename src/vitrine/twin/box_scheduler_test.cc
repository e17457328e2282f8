#include "vitrine/twin/box_scheduler.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <thread>

#include "vitrine/core/error.h"
#include "vitrine/twin/detector_worker.h"
#include "vitrine/twin/twin_run.h"

namespace vitrine::twin {
namespace {

// Records the frames it is called on; reports one person box whose x is the frame index.
class CountingDetector final : public BoxDetector {
 public:
  explicit CountingDetector(std::vector<int>* calls, std::mutex* mutex = nullptr, int sleep_ms = 0) : calls_(calls), mutex_(mutex), sleep_ms_(sleep_ms) {}
  std::vector<DetectedBox> Detect(const Frame& frame) override {
    if (sleep_ms_ > 0) std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms_));  // overlap with the caller, not a timing check
    if (frame.index < 0) throw InputError(frame.name, "negative frame");
    std::unique_lock<std::mutex> lock;
    if (mutex_) lock = std::unique_lock(*mutex_);
    calls_->push_back(frame.index);
    return {{cv::Rect2f(static_cast<float>(frame.index), 10, 20, 20), "person", 0.9f, 0}};
  }

 private:
  std::vector<int>* calls_;
  std::mutex* mutex_;
  int sleep_ms_;
};

Frame MakeFrame(int index, double fps = 30) {
  Frame f;
  f.image = cv::Mat(60, 80, CV_8UC3, cv::Scalar::all(100 + index % 50));
  f.index = index;
  f.time_s = index / fps;
  f.name = "frame " + std::to_string(index);
  return f;
}

const std::vector<std::string> kClasses = {"person", "chair", "keyboard", "dining table"};

TEST(BoxScheduler, EveryNthFrameIsDetectedAndTheRestTracked) {
  std::vector<int> calls;
  DetectScheduleOptions o;
  o.detect_every = 4;
  TwinState state;
  BoxScheduler s(std::make_unique<CountingDetector>(&calls), o, kClasses, state.options().mobility);
  for (int i = 0; i <= 13; ++i) {
    const ScheduledBoxes b = s.Next(MakeFrame(i), state);
    const bool detect_frame = i % 4 == 0;
    EXPECT_EQ(b.detector_run, detect_frame) << i;
    EXPECT_EQ(b.detected_on, detect_frame ? i : -1) << i;
    // After a detection every class is covered; in between only the movable (tracked) ones.
    EXPECT_TRUE(b.covered[static_cast<int>(Mobility::kMovable)]) << i;
    EXPECT_EQ(b.covered[static_cast<int>(Mobility::kImmovable)], detect_frame) << i;
    ASSERT_FALSE(b.boxes.empty()) << i;
    EXPECT_EQ(b.boxes[0].detected, detect_frame) << i;
    state.Update({}, MakeFrame(i).time_s, nullptr, &b.covered);
  }
  EXPECT_EQ(calls, (std::vector<int>{0, 4, 8, 12}));
  EXPECT_EQ(s.detector_runs(), 4);
}

TEST(BoxScheduler, WithoutTheTrackerFramesBetweenDetectionsCoverNothing) {
  std::vector<int> calls;
  DetectScheduleOptions o;
  o.detect_every = 3;
  o.track = false;
  TwinState state;
  BoxScheduler s(std::make_unique<CountingDetector>(&calls), o, kClasses, state.options().mobility);
  for (int i = 0; i <= 6; ++i) {
    const ScheduledBoxes b = s.Next(MakeFrame(i), state);
    EXPECT_EQ(b.covered[0], i % 3 == 0) << i;
    EXPECT_EQ(b.boxes.empty(), i % 3 != 0) << i;
    if (!b.boxes.empty()) EXPECT_EQ(b.boxes[0].track_id, 0);
  }
  EXPECT_EQ(calls, (std::vector<int>{0, 3, 6}));
}

TEST(BoxScheduler, DetectorOnlyRunsWhenAMobilityClassIsDue) {
  std::vector<int> calls;
  TwinOptions to;
  to.mobility.period_s[0] = 1.0;   // movable every second
  to.mobility.period_s[1] = 300;
  to.mobility.period_s[2] = 86400;
  TwinState state(to);
  BoxScheduler s(std::make_unique<CountingDetector>(&calls), {}, kClasses, state.options().mobility);
  for (int i = 0; i <= 75; ++i) {
    const ScheduledBoxes b = s.Next(MakeFrame(i), state);
    state.Update({}, MakeFrame(i).time_s, nullptr, &b.covered);
  }
  // Frame 0: everything due; then only the movable class, once a second (frames 30 and 60).
  EXPECT_EQ(calls, (std::vector<int>{0, 30, 60}));
  EXPECT_FALSE(state.IsDue(Mobility::kPartiallyMovable, 75 / 30.0));
  // With --detect-every 4 as well: the first frame at least 4 after the last run on which something is due.
  calls.clear();
  TwinState again(to);
  DetectScheduleOptions every4;
  every4.detect_every = 4;
  BoxScheduler t(std::make_unique<CountingDetector>(&calls), every4, kClasses, again.options().mobility);
  for (int i = 0; i <= 75; ++i) {
    const ScheduledBoxes b = t.Next(MakeFrame(i), again);
    again.Update({}, MakeFrame(i).time_s, nullptr, &b.covered);
  }
  EXPECT_EQ(calls, (std::vector<int>{0, 30, 60}));
}

TEST(DetectorWorker, ResultsAreTaggedWithTheirFrameAndItStopsCleanly) {
  std::vector<int> calls;
  std::mutex mutex;
  DetectorWorker w(std::make_unique<CountingDetector>(&calls, &mutex, 2));
  std::vector<std::shared_ptr<const DetectionResult>> results;
  for (int i = 0; i < 20; ++i) {
    w.Submit(MakeFrame(i));
    for (auto& r : w.TakeResults()) results.push_back(r);
  }
  w.WaitIdle();
  EXPECT_FALSE(w.Busy());
  for (auto& r : w.TakeResults()) results.push_back(r);
  ASSERT_FALSE(results.empty());
  int previous = -1;
  for (const auto& r : results) {
    EXPECT_GT(r->frame_index, previous);  // in order, each frame once
    previous = r->frame_index;
    ASSERT_EQ(r->boxes.size(), 1u);
    EXPECT_EQ(r->boxes[0].box.x, static_cast<float>(r->frame_index));  // made on that frame
    EXPECT_DOUBLE_EQ(r->time_s, r->frame_index / 30.0);
  }
  EXPECT_EQ(results.back()->frame_index, 19);  // the latest frame is never dropped
  EXPECT_EQ(static_cast<int>(results.size()) + w.dropped(), 20);
  w.Stop();
  w.Stop();  // idempotent
  EXPECT_THROW(w.Submit(MakeFrame(20)), std::logic_error);
}

TEST(DetectorWorker, ErrorsOnTheWorkerReachTheCaller) {
  std::vector<int> calls;
  DetectorWorker w(std::make_unique<CountingDetector>(&calls));
  w.Submit(MakeFrame(-1));
  w.WaitIdle();
  EXPECT_THROW(w.TakeResults(), InputError);
  EXPECT_TRUE(w.TakeResults().empty());  // reported once
  // Destroyed with a frame in flight: joins without hanging.
  DetectorWorker busy(std::make_unique<CountingDetector>(&calls, nullptr, 20));
  busy.Submit(MakeFrame(1));
  busy.Submit(MakeFrame(2));
}

TEST(BoxScheduler, AsyncResultsArriveLaterAndAreTracked) {
  std::vector<int> calls;
  std::mutex mutex;
  DetectScheduleOptions o;
  o.async = true;
  TwinState state;
  auto s = std::make_unique<BoxScheduler>(std::make_unique<CountingDetector>(&calls, &mutex, 1), o, kClasses, state.options().mobility);
  int applied_on = -1, detected_on = -1;
  for (int i = 0; i < 2000 && applied_on < 0; ++i) {
    const ScheduledBoxes b = s->Next(MakeFrame(i), state);
    EXPECT_TRUE(b.detector_run);  // every frame is offered
    if (b.detected_on >= 0) {
      applied_on = i;
      detected_on = b.detected_on;
      ASSERT_EQ(b.boxes.size(), 1u);
      EXPECT_GT(b.boxes[0].track_id, 0);
      EXPECT_TRUE(b.covered[2]);
    }
    state.Update({}, MakeFrame(i).time_s, nullptr, &b.covered);
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_GE(applied_on, 0);
  EXPECT_LT(detected_on, applied_on);  // made on an older frame, applied on a later one
  s.reset();  // stops the worker
  std::lock_guard lock(mutex);
  EXPECT_FALSE(calls.empty());
}

TEST(BoxScheduler, BadOptionsNameTheFlag) {
  DetectScheduleOptions o;
  o.detect_every = 0;
  try {
    o.Check();
    FAIL() << "accepted --detect-every 0";
  } catch (const OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("--detect-every"), std::string::npos) << e.what();
  }
  TwinRunOptions r;
  r.source = "synth";
  r.tracker = "kalman";
  try {
    r.Check();
    FAIL() << "accepted --tracker kalman";
  } catch (const OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("--tracker"), std::string::npos) << e.what();
  }
  r.tracker = "lk";
  r.schedule.detect_every = -2;
  EXPECT_THROW(r.Check(), OptionsError);
  std::vector<int> calls;
  TwinState state;
  EXPECT_THROW(BoxScheduler(nullptr, {}, kClasses, state.options().mobility), std::invalid_argument);
}

}  // namespace
}  // namespace vitrine::twin
