#pragma once
// In-process digital-twin state: tracked objects with a class, a mobility class
// and the update schedule that goes with it (movable: every frame, partially
// movable: every 5 min, immovable: every 24 h, all configurable), plus
// occupancy and asset-use statistics over time. Time is passed in (seconds),
// so a fake clock drives it in tests and replays.
#include <Eigen/Core>
#include <array>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/detect/classes.h"

namespace vitrine::twin {

// One mobility vocabulary for the whole object pipeline: the detector's classes of
// interest carry it, the twin schedules by it.
using detect::Mobility;
using detect::MobilityName;
// Throws OptionsError for an unknown name.
Mobility ParseMobility(const std::string& name);

struct MobilityConfig {
  // Defaults: detect::DefaultClassConfig() (seed B's classes of interest and periods).
  MobilityConfig();
  // COCO class names and periods taken from the detector's class configuration.
  static MobilityConfig FromClassConfig(const detect::ClassConfig& classes);

  // COCO class names -> mobility.
  std::map<std::string, Mobility> class_mobility;
  Mobility unknown_class = Mobility::kMovable;  // classes not listed
  // Update period per mobility class, seconds (0: every frame).
  double period_s[3] = {0.0, 0.0, 0.0};

  Mobility MobilityOf(const std::string& object_class) const;
  double Period(Mobility m) const { return period_s[static_cast<int>(m)]; }
  void Check() const;

 private:
  struct Empty {};
  explicit MobilityConfig(Empty) {}
};
// .yaml/.yml: the detector's class configuration (e.g. data/detect/office_classes.yaml).
// .json: {"periods_s": {"movable": 0, "partially_movable": 300, "immovable": 86400},
//        "classes": {"person": "movable", ...}, "unknown_class": "movable"}; every key optional,
// listed classes replace the defaults' entry. Throws InputError naming the file.
MobilityConfig LoadMobilityConfig(const fs::path& path);

struct Observation {
  std::string object_class;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();    // floor plan (m)
  double yaw_deg = std::numeric_limits<double>::quiet_NaN();  // NaN: unknown
  double confidence = 1.0;
};

struct TwinObject {
  int id = 0;
  std::string object_class;
  Mobility mobility = Mobility::kMovable;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double yaw_deg = std::numeric_limits<double>::quiet_NaN();
  double first_seen = 0, last_seen = 0;
  int updates = 0;           // scheduled updates in which it was observed
  int missed = 0;            // consecutive scheduled updates without it
  double distance_moved = 0; // m, total
  int moves = 0;             // position changes above the move threshold
  // What sinks last received (kMoved is published when the state drifts this far).
  Eigen::Vector2d published_position = Eigen::Vector2d::Zero();
  double published_yaw_deg = std::numeric_limits<double>::quiet_NaN();
  // Statistics (seconds).
  double observed_s = 0;     // time it was present in the twin
  double in_use_s = 0;       // time an occupant was within the use radius
};

struct TwinChange {
  enum class Kind { kAdded, kMoved, kRemoved };
  Kind kind = Kind::kAdded;
  double time = 0;
  TwinObject object;  // state after the change (before removal for kRemoved)
};
const char* ChangeKindName(TwinChange::Kind k);

// Where changes go (the twin server plugs in here).
class TwinSink {
 public:
  virtual ~TwinSink() = default;
  virtual void Publish(const std::vector<TwinChange>& changes, double time) = 0;
};

struct TwinOptions {
  MobilityConfig mobility;
  double match_distance = 1.5;     // m: an observation continues an object of its class within this (people walk ~1.2 m/s)
  double move_threshold = 0.05;    // m: smaller displacements are noise, not moves
  double yaw_threshold_deg = 5;    // yaw changes above this also count as moves
  int max_missed = 3;              // removed after this many scheduled updates without it
  double smoothing = 0.5;          // position update: new = old + smoothing * (observed - old); 1 = no smoothing
  std::vector<std::string> occupant_classes = {"person"};
  double use_radius = 1.0;         // m: an asset is in use while an occupant is this close
  double max_frame_gap_s = 10;     // statistics ignore longer gaps between frames
  // Occupancy grid over the floor plan.
  Eigen::Vector2d grid_origin = Eigen::Vector2d(-10, -10);
  double grid_cell = 0.25;
  int grid_cols = 80, grid_rows = 80;
  void Check() const;
};

struct OccupancyGrid {
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();
  double cell = 0.25;
  int cols = 0, rows = 0;
  std::vector<double> seconds;  // occupant-seconds per cell, row-major, row 0 at origin.y
  double At(int col, int row) const { return seconds[static_cast<std::size_t>(row) * cols + col]; }
};

class TwinState {
 public:
  explicit TwinState(const TwinOptions& options = {});

  // Applies one frame's observations at time `t` (seconds, non-decreasing; throws
  // std::invalid_argument when time goes back). Only the mobility classes that are
  // due at `t` are updated; the others' observations are ignored until their next
  // due time. Returns the changes, which are also published to the sink if one is set.
  // `object_ids` (optional) receives, per observation, the id of the twin object it
  // updated or created, or 0 when it was ignored (its class not due, no position).
  // `observed` (optional): the mobility classes these observations stand for, indexed by
  // Mobility (null: all); a due class that is not observed is left alone and stays due
  // (a frame whose boxes were carried by a tracker says nothing new about desks).
  std::vector<TwinChange> Update(const std::vector<Observation>& observations, double t, std::vector<int>* object_ids = nullptr,
                                 const std::array<bool, 3>* observed = nullptr);

  // True when mobility class `m` would be updated by a frame at time `t`.
  bool IsDue(Mobility m, double t) const;
  // Time of the next scheduled update of `m` (after its last one); -inf before the first.
  double NextDue(Mobility m) const;

  const std::vector<TwinObject>& objects() const { return objects_; }
  const TwinObject* Find(int id) const;
  const OccupancyGrid& occupancy() const { return occupancy_; }
  const TwinOptions& options() const { return options_; }
  double elapsed_s() const { return elapsed_; }

  void SetSink(TwinSink* sink) { sink_ = sink; }
  // Snapshot as JSON text (objects with statistics, schedule).
  std::string ToJson() const;

 private:
  void UpdateStatistics(double dt);

  TwinOptions options_;
  std::vector<TwinObject> objects_;
  double last_update_[3];
  bool updated_[3] = {false, false, false};
  double last_frame_ = 0;
  bool has_frame_ = false;
  double elapsed_ = 0;
  int next_id_ = 1;
  OccupancyGrid occupancy_;
  TwinSink* sink_ = nullptr;
};

}  // namespace vitrine::twin
