#pragma once
// Carries detection boxes from frame to frame between detections: pyramidal
// Lucas-Kanade flow of a grid of points inside each box, a forward-backward check,
// then the median shift and the median change of point distances (scale) move the
// box ("median flow"). Detections made on an older frame k (a detector on another
// thread) are associated with the tracks' boxes *at frame k* (greedy IoU, same
// class) and then brought to the current frame by the track's own motion since k;
// unmatched ones start tracks, propagated from frame k by flow; tracks missed by a
// few detections in a row are dropped.
#include <deque>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "vitrine/twin/box_detector.h"

namespace vitrine::twin {

struct BoxTrackerOptions {
  bool optical_flow = true;  // false: boxes stay where they were detected (association only)
  int grid = 6;              // grid x grid points inside each box
  int window = 15;           // LK window side (px)
  int levels = 3;            // pyramid levels above the image
  float max_fb_error = 1.5f; // px: points whose forward-backward error is larger are dropped
  int min_points = 4;        // fewer good points: the box holds still this frame
  double match_iou = 0.3;    // a detection continues a track of its class above this IoU
  int max_missed = 2;        // dropped after more detections in a row without it
  int history = 30;          // frames of box history (and grey images) kept, for late detections
  // Classes whose boxes are not flowed (things that do not move between their detections).
  std::vector<std::string> still_classes;
  void Check() const;
};

struct Track {
  int id = 0;
  std::string object_class;
  cv::Rect2f box;  // at the current frame
  float score = 0;
  int truth_id = 0;
  int last_detected = -1;  // frame of the detection last matched
  int missed = 0;          // detections in a row without it
  bool flowed = false;     // the last Track() moved it by flow
  std::deque<std::pair<int, cv::Rect2f>> history;  // (frame, box), oldest first, ends at the current frame
};

class BoxTracker {
 public:
  explicit BoxTracker(const BoxTrackerOptions& options = {});
  ~BoxTracker();
  BoxTracker(BoxTracker&&) noexcept;
  BoxTracker& operator=(BoxTracker&&) noexcept;

  // Advances every track to `image` (BGR or grey), frame `frame_index` (increasing).
  void Track(const cv::Mat& image, int frame_index);
  // Applies detections made on frame `detected_on` (<= the current frame, and not older
  // than the history). Returns, per detection, the id of the track it continued or started.
  std::vector<int> Correct(const std::vector<DetectedBox>& detections, int detected_on);

  const std::vector<twin::Track>& tracks() const { return tracks_; }
  int current_frame() const { return frame_; }
  const BoxTrackerOptions& options() const { return options_; }

 private:
  struct Images;
  BoxTrackerOptions options_;
  std::vector<twin::Track> tracks_;
  std::unique_ptr<Images> images_;
  int frame_ = -1;
  int next_id_ = 1;
};

// Intersection over union of two boxes (0 when either is empty).
double BoxIou(const cv::Rect2f& a, const cv::Rect2f& b);

}  // namespace vitrine::twin
