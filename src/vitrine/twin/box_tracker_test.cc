#include "vitrine/twin/box_tracker.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::twin {
namespace {

// A textured patch (the "object") moving over a textured background: the rendered
// frame `i` and the patch's true box in it.
struct MovingScene {
  cv::Mat background, patch;
  cv::Point2f start{60, 50}, velocity{3.0f, 1.5f};
  MovingScene() {
    cv::RNG rng(7);
    cv::Mat noise(240, 320, CV_8UC1);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(noise, background, cv::Size(0, 0), 2.0);
    cv::Mat p(60, 40, CV_8UC1);
    rng.fill(p, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(p, patch, cv::Size(0, 0), 1.5);
    patch = patch * 1.5;
  }
  cv::Rect2f Box(int i, cv::Point2f at) const { return {at.x + velocity.x * i, at.y + velocity.y * i, static_cast<float>(patch.cols), static_cast<float>(patch.rows)}; }
  cv::Mat Render(int i, const std::vector<cv::Point2f>& objects) const {
    cv::Mat img = background.clone();
    for (const auto& at : objects) {
      const cv::Rect2f b = Box(i, at);
      patch.copyTo(img(cv::Rect(cv::Point(static_cast<int>(std::lround(b.x)), static_cast<int>(std::lround(b.y))), patch.size())));
    }
    cv::Mat bgr;
    cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
    return bgr;
  }
};

void ExpectNear(const cv::Rect2f& a, const cv::Rect2f& b, float tol) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.width, b.width, tol);
  EXPECT_NEAR(a.height, b.height, tol);
}

TEST(BoxTracker, FollowsAMovingBoxBetweenDetections) {
  const MovingScene s;
  BoxTracker tracker;
  tracker.Track(s.Render(0, {s.start}), 0);
  const auto ids = tracker.Correct({{s.Box(0, s.start), "person", 0.9f, 0}}, 0);
  ASSERT_EQ(ids.size(), 1u);
  for (int i = 1; i <= 12; ++i) {
    tracker.Track(s.Render(i, {s.start}), i);
    ASSERT_EQ(tracker.tracks().size(), 1u);
    EXPECT_TRUE(tracker.tracks()[0].flowed) << i;
    ExpectNear(tracker.tracks()[0].box, s.Box(i, s.start), 1.5f);
  }
  EXPECT_EQ(tracker.tracks()[0].id, ids[0]);
  // Without flow the box stays where it was detected.
  BoxTrackerOptions still;
  still.optical_flow = false;
  BoxTracker held(still);
  held.Track(s.Render(0, {s.start}), 0);
  held.Correct({{s.Box(0, s.start), "person", 0.9f, 0}}, 0);
  for (int i = 1; i <= 5; ++i) held.Track(s.Render(i, {s.start}), i);
  ExpectNear(held.tracks()[0].box, s.Box(0, s.start), 1e-3f);
}

TEST(BoxTracker, LateDetectionIsBroughtToTheCurrentFrame) {
  const MovingScene s;
  BoxTracker tracker;
  for (int i = 0; i <= 6; ++i) tracker.Track(s.Render(i, {s.start}), i);
  // A detector thread finishes frame 2 while frame 6 is current: the new track starts at frame 6's box.
  tracker.Correct({{s.Box(2, s.start), "person", 0.8f, 0}}, 2);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  ExpectNear(tracker.tracks()[0].box, s.Box(6, s.start), 2.0f);
  // A later result for frame 4 continues that track (its box at frame 4 is known) and keeps it at frame 6.
  tracker.Track(s.Render(7, {s.start}), 7);
  const auto ids = tracker.Correct({{s.Box(4, s.start), "person", 0.8f, 0}}, 4);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(ids[0], tracker.tracks()[0].id);
  ExpectNear(tracker.tracks()[0].box, s.Box(7, s.start), 2.0f);
  EXPECT_THROW(tracker.Correct({}, 8), std::invalid_argument);  // from the future
}

TEST(BoxTracker, AssociationKeepsIdsAndDropsMissedTracks) {
  const MovingScene s;
  const cv::Point2f a{40, 40}, b{200, 120};
  BoxTrackerOptions o;
  o.max_missed = 1;
  BoxTracker tracker(o);
  tracker.Track(s.Render(0, {a, b}), 0);
  const auto first = tracker.Correct({{s.Box(0, a), "person", 1, 0}, {s.Box(0, b), "person", 1, 0}}, 0);
  ASSERT_EQ(first.size(), 2u);
  EXPECT_NE(first[0], first[1]);
  for (int i = 1; i <= 8; ++i) tracker.Track(s.Render(i, {a, b}), i);
  // Detections in the other order keep their identities; a chair where a person is makes a new track.
  const auto again = tracker.Correct({{s.Box(8, b), "person", 1, 0}, {s.Box(8, a), "person", 1, 0}, {s.Box(8, a), "chair", 1, 0}}, 8);
  EXPECT_EQ(again[0], first[1]);
  EXPECT_EQ(again[1], first[0]);
  EXPECT_NE(again[2], first[0]);
  EXPECT_NE(again[2], first[1]);
  EXPECT_EQ(tracker.tracks().size(), 3u);
  // Person b is missed by two detections in a row (max_missed 1): gone after the second.
  for (int i = 9; i <= 10; ++i) {
    tracker.Track(s.Render(i, {a, b}), i);
    tracker.Correct({{s.Box(i, a), "person", 1, 0}, {s.Box(i, a), "chair", 1, 0}}, i);
  }
  ASSERT_EQ(tracker.tracks().size(), 2u);
  for (const auto& t : tracker.tracks()) EXPECT_NE(t.id, first[1]);
}

TEST(BoxTracker, StillClassesAreNotFlowed) {
  const MovingScene s;
  BoxTrackerOptions o;
  o.still_classes = {"dining table"};
  BoxTracker tracker(o);
  tracker.Track(s.Render(0, {s.start}), 0);
  tracker.Correct({{s.Box(0, s.start), "dining table", 1, 0}}, 0);
  for (int i = 1; i <= 4; ++i) tracker.Track(s.Render(i, {s.start}), i);
  ExpectNear(tracker.tracks()[0].box, s.Box(0, s.start), 1e-3f);
  EXPECT_FALSE(tracker.tracks()[0].flowed);
}

TEST(BoxTracker, BadOptionsAndCallsAreRefused) {
  BoxTrackerOptions o;
  o.grid = 1;
  EXPECT_THROW(BoxTracker{o}, OptionsError);
  o = {};
  o.match_iou = 0;
  EXPECT_THROW(BoxTracker{o}, OptionsError);
  o = {};
  o.history = 0;
  EXPECT_THROW(BoxTracker{o}, OptionsError);
  BoxTracker t;
  EXPECT_THROW(t.Correct({}, 0), std::logic_error);  // before any frame
  t.Track(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(90)), 3);
  EXPECT_THROW(t.Track(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(90)), 3), std::invalid_argument);
  EXPECT_THROW(t.Track(cv::Mat(), 4), std::invalid_argument);
  EXPECT_NEAR(BoxIou({0, 0, 10, 10}, {5, 0, 10, 10}), 50.0 / 150.0, 1e-6);
  EXPECT_DOUBLE_EQ(BoxIou({0, 0, 0, 0}, {0, 0, 0, 0}), 0.0);
}

}  // namespace
}  // namespace vitrine::twin
