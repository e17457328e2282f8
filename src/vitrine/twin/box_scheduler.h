#pragma once
// When the twin loop detects, and what it does in between: detections on every
// n-th frame (synchronous, reproducible) or on a worker thread that takes the latest
// frame (live sources); a box tracker carries the boxes to every frame in between, so
// classes updated every frame (person, chair) still are. The detector only runs when
// some mobility class is due (TwinState::IsDue); a frame without a detection covers
// only the tracked (movable) classes, so the other due classes wait for the next one.
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "vitrine/twin/box_detector.h"
#include "vitrine/twin/box_tracker.h"
#include "vitrine/twin/twin_state.h"

namespace vitrine::twin {

class DetectorWorker;

struct DetectScheduleOptions {
  int detect_every = 1;  // detect on frames 0, N, 2N, ... (async: offer every n-th frame)
  bool async = false;    // the detector runs on its own thread (results arrive frames later)
  bool track = true;     // carry boxes between detections (false: frames without a detection update nothing)
  BoxTrackerOptions tracker;
  void Check() const;  // names --detect-every
};

struct ScheduledBox {
  DetectedBox box;        // at the current frame
  int track_id = 0;       // 0 without the tracker
  bool detected = false;  // from the detection applied on this frame (not carried)
};

struct ScheduledBoxes {
  std::vector<ScheduledBox> boxes;
  // Mobility classes the boxes stand for on this frame (all after a detection; the
  // movable ones on a tracked frame; none otherwise).
  std::array<bool, 3> covered{false, false, false};
  bool detector_run = false;  // sync: the detector ran on this frame; async: this frame was offered to it
  int detected_on = -1;       // frame of the detection applied on this frame (-1: none)
  double detect_ms = 0;       // on this thread (sync), or the worker's time for the applied result (async)
  double track_ms = 0;
};

class BoxScheduler {
 public:
  // `classes`: the COCO names of the classes of interest (they decide which mobility
  // classes exist); their mobility and periods come from the state passed to Next().
  BoxScheduler(std::unique_ptr<BoxDetector> detector, const DetectScheduleOptions& options, const std::vector<std::string>& classes,
               const MobilityConfig& mobility);
  ~BoxScheduler();
  ScheduledBoxes Next(const Frame& frame, const TwinState& state);
  int detector_runs() const { return detector_runs_; }
  int detections_applied() const { return applied_; }
  const DetectScheduleOptions& options() const { return options_; }

 private:
  void Apply(const std::vector<DetectedBox>& detections, int detected_on, ScheduledBoxes& out);
  void EmitTracks(ScheduledBoxes& out, const std::vector<int>& detected_ids) const;

  DetectScheduleOptions options_;
  std::vector<std::string> classes_;
  std::array<bool, 3> present_{false, false, false};  // mobility classes with classes of interest
  std::unique_ptr<BoxDetector> detector_;              // sync
  std::unique_ptr<DetectorWorker> worker_;             // async
  std::unique_ptr<BoxTracker> tracker_;
  int last_run_ = -1;
  int detector_runs_ = 0, applied_ = 0;
};

}  // namespace vitrine::twin
