#include "vitrine/twin/box_scheduler.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

#include "vitrine/core/error.h"
#include "vitrine/twin/detector_worker.h"

namespace vitrine::twin {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

void DetectScheduleOptions::Check() const {
  ProblemList p("detection schedule");
  p.Require(detect_every >= 1 && detect_every <= 100000, fmt::format("--detect-every must be in [1, 100000], got {}", detect_every));
  p.ThrowIfAny();
  tracker.Check();
}

BoxScheduler::BoxScheduler(std::unique_ptr<BoxDetector> detector, const DetectScheduleOptions& options, const std::vector<std::string>& classes,
                           const MobilityConfig& mobility)
    : options_(options), classes_(classes) {
  options_.Check();
  if (!detector) throw std::invalid_argument("BoxScheduler: no detector");
  for (const auto& c : classes_) present_[static_cast<int>(mobility.MobilityOf(c))] = true;
  if (options_.track) {
    BoxTrackerOptions to = options_.tracker;
    for (const auto& c : classes_)  // only what may move between detections is flowed
      if (mobility.MobilityOf(c) != Mobility::kMovable) to.still_classes.push_back(c);
    tracker_ = std::make_unique<BoxTracker>(to);
  }
  if (options_.async) worker_ = std::make_unique<DetectorWorker>(std::move(detector));
  else detector_ = std::move(detector);
}

BoxScheduler::~BoxScheduler() = default;

void BoxScheduler::EmitTracks(ScheduledBoxes& out, const std::vector<int>& detected_ids) const {
  for (const Track& t : tracker_->tracks()) {
    ScheduledBox b;
    b.box = {t.box, t.object_class, t.score, t.truth_id};
    b.track_id = t.id;
    b.detected = std::find(detected_ids.begin(), detected_ids.end(), t.id) != detected_ids.end();
    out.boxes.push_back(b);
  }
}

void BoxScheduler::Apply(const std::vector<DetectedBox>& detections, int detected_on, ScheduledBoxes& out) {
  applied_++;
  out.detected_on = detected_on;
  out.covered = {true, true, true};
  out.boxes.clear();
  if (!tracker_) {
    for (const auto& d : detections) out.boxes.push_back({d, 0, true});
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<int> ids = tracker_->Correct(detections, detected_on);
  out.track_ms += MsSince(t0);
  EmitTracks(out, ids);
}

ScheduledBoxes BoxScheduler::Next(const Frame& frame, const TwinState& state) {
  ScheduledBoxes out;
  if (tracker_) {
    const auto t0 = std::chrono::steady_clock::now();
    tracker_->Track(frame.image, frame.index);
    out.track_ms = MsSince(t0);
    // Between detections the flowed (movable) classes are current; the others wait.
    if (applied_ > 0 && tracker_->options().optical_flow) {
      out.covered[static_cast<int>(Mobility::kMovable)] = true;
      EmitTracks(out, {});
    }
  }
  bool due = false;
  for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable})
    due = due || (present_[static_cast<int>(m)] && state.IsDue(m, frame.time_s));
  const bool run = due && (last_run_ < 0 || frame.index - last_run_ >= options_.detect_every);
  if (!worker_) {
    if (run) {
      const auto t0 = std::chrono::steady_clock::now();
      const std::vector<DetectedBox> dets = detector_->Detect(frame);
      out.detect_ms = MsSince(t0);
      out.detector_run = true;
      last_run_ = frame.index;
      detector_runs_++;
      Apply(dets, frame.index, out);
    }
    return out;
  }
  auto results = worker_->TakeResults();
  if (!results.empty()) {
    // Every result goes through the tracker in order (association); the newest stands.
    for (const auto& r : results) {
      out.detect_ms = r->detect_ms;
      Apply(r->boxes, tracker_ ? r->frame_index : frame.index, out);
    }
    if (!tracker_) out.detected_on = results.back()->frame_index;  // stale boxes, shown as they were
  }
  if (run) {
    worker_->Submit(frame);
    out.detector_run = true;
    last_run_ = frame.index;
    detector_runs_++;
  }
  return out;
}

}  // namespace vitrine::twin
