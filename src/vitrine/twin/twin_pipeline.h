#pragma once
// The twin update loop for one camera: boxes (a detector, or the synthetic
// office's exact boxes) -> yaw of box-like objects -> image -> floor mapping ->
// TwinState::Update (mobility schedule, tracking) -> sink. Each stage is an
// existing module; this file only wires them and decides which point of a box
// stands for the object on the floor plan.
#include <limits>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/detect/classes.h"
#include "vitrine/detect/detector.h"
#include "vitrine/mapping/mapping_model.h"
#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/twin/box_scheduler.h"
#include "vitrine/twin/frame_source.h"
#include "vitrine/twin/twin_state.h"

namespace vitrine::twin {

// Which image point stands for an object and where it is in 3-D: the bottom centre
// of the box (things standing on the floor or a desk) or the box centre (flat things
// lying on a surface), on a support plane `support_height` m above the floor; with
// camera geometry the point is then pushed `footprint_radius` m away from the camera
// along the floor, because the lowest visible point is the object's near edge.
struct Placement {
  enum class Anchor { kBottomCenter, kCenter };
  Anchor anchor = Anchor::kBottomCenter;
  double support_height = 0;
  double footprint_radius = 0;
  bool estimate_yaw = false;
  pose::YawOptions::Shape yaw_shape = pose::YawOptions::Shape::kAuto;
};
// person, chair, desk, couch, refrigerator on the floor; monitor, laptop on desks
// (0.75 m); keyboard and mouse lying on desks. Yaw for keyboard, laptop, tv, mouse.
std::map<std::string, Placement> DefaultPlacements();

// Image -> floor plan: a fitted mapping model (any of mapping/, for the floor at
// the heights it was fitted for), or the camera's pose w.r.t. the floor.
class FloorMapper {
 public:
  explicit FloorMapper(std::shared_ptr<const mapping::MappingModel> model);
  explicit FloorMapper(const pose::PlaneCamera& floor_camera);
  // Floor position of an object placed as `p` with box `box`.
  Eigen::Vector2d Map(const cv::Rect2f& box, const Placement& p) const;
  bool has_geometry() const { return has_geometry_; }
  const pose::PlaneCamera& geometry() const { return geometry_; }
  std::string Describe() const;

 private:
  std::shared_ptr<const mapping::MappingModel> model_;
  pose::PlaneCamera geometry_;
  bool has_geometry_ = false;
};

struct TwinPipelineOptions {
  detect::ClassConfig classes = detect::DefaultClassConfig();  // what is tracked (others are dropped)
  std::map<std::string, Placement> placements = DefaultPlacements();
  pose::YawOptions yaw;
  float min_score = 0.3f;
  int min_box_pixels = 8;   // boxes narrower or lower than this are dropped
  DetectScheduleOptions schedule;  // detect every n-th frame / on a thread, track in between
  void Check() const;
};

struct FrameObservation {
  Observation observation;
  cv::Rect2f box;
  float score = 1;
  bool yaw_ok = false;
  int truth_id = 0;  // synthetic source: the world item the box belongs to
  int twin_id = 0;   // the twin object this observation updated or created (0: its class was not due)
  int track_id = 0;  // the box tracker's track (0: no tracker)
  bool detected = true;  // from a detection applied on this frame (false: carried by the tracker)
};

struct FrameReport {
  int index = 0;
  double time_s = 0;
  std::vector<FrameObservation> observations;
  std::vector<TwinChange> changes;
  bool detector_run = false;  // see ScheduledBoxes
  int detected_on = -1;       // frame of the detection applied on this frame (-1: boxes carried or none)
  double detect_ms = 0, track_ms = 0, yaw_ms = 0, map_ms = 0, update_ms = 0;
};

class TwinPipeline {
 public:
  // `detector` (borrowed, outliving the pipeline) may be null: frames must then carry
  // ground-truth boxes (synthetic source).
  TwinPipeline(detect::Detector* detector, FloorMapper mapper, TwinState& state, const TwinPipelineOptions& options = {});
  // Boxes from `boxes` (a model or the truth), scheduled by options.schedule.
  TwinPipeline(std::unique_ptr<BoxDetector> boxes, FloorMapper mapper, TwinState& state, const TwinPipelineOptions& options = {});
  ~TwinPipeline();
  FrameReport Process(const Frame& frame);
  const TwinPipelineOptions& options() const { return options_; }
  const BoxScheduler& scheduler() const { return *scheduler_; }

 private:
  FloorMapper mapper_;
  TwinState& state_;
  TwinPipelineOptions options_;
  std::unique_ptr<BoxScheduler> scheduler_;
};

// How well the twin matches the synthetic world: per class, each true item is paired
// with the nearest unpaired twin object of its class (greedy by distance, within
// `max_distance`); unpaired ones on either side are misses / extras.
struct ClassAccuracy {
  std::string object_class;
  int truth = 0, twin = 0, matched = 0;
  double mean_error_m = 0, max_error_m = 0;
  double mean_yaw_error_deg = std::numeric_limits<double>::quiet_NaN();  // over matched items with yaw on both sides
};
std::vector<ClassAccuracy> EvaluateAgainstWorld(const TwinState& state, const std::vector<WorldItem>& world, double max_distance = 1.0);
std::string FormatAccuracyTable(const std::vector<ClassAccuracy>& rows);

// The frame with each observation's box, class label, twin id (nearest object after
// the update), yaw and floor position.
cv::Mat DrawTwinFrame(const cv::Mat& image, const FrameReport& report, const TwinState& state);
// Top-down floor plan of the twin's objects (colour per mobility, yaw arrows, ids),
// `extent` the plan's [min, max] corners in metres.
cv::Mat RenderFloorPlan(const TwinState& state, const Eigen::Vector2d& min, const Eigen::Vector2d& max, int pixels_per_metre = 80,
                        const std::vector<WorldItem>* truth = nullptr);

}  // namespace vitrine::twin
