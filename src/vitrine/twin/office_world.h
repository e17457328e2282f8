#pragma once
// Ground truth of a simulated office over time: desks in two rows with a keyboard
// and a laptop on each and a chair in front, and people who walk in from the door,
// sit at desks (pulling the chair out) and leave again; keyboards and laptops are
// nudged now and then. Both the observation-level simulation (office_simulation.h)
// and the rendered synthetic camera (office_render.h) are driven by it.
#include <Eigen/Core>
#include <random>
#include <string>
#include <vector>

namespace vitrine::twin {

struct OfficeWorldOptions {
  int desks = 4;
  int people = 3;
  double nudge_interval_s = 900;  // mean time between nudges of one keyboard/laptop
  double walking_speed = 1.0;     // m/s
  unsigned seed = 1;
  void Check() const;
};

// One thing in the office. `id` is stable for the item's lifetime (ground truth
// for tracking checks); yaw in degrees about +Z from +X, NaN where it has none.
struct WorldItem {
  int id = 0;
  std::string object_class;  // COCO name
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // floor plan (m), centre of the footprint
  double yaw_deg = 0;
  Eigen::Vector2d heading = Eigen::Vector2d::UnitX();  // people: walking direction
  double gait_phase = 0;                               // people: radians (0 while sitting/standing)
  bool sitting = false;
  bool inside = true;
};

class OfficeWorld {
 public:
  explicit OfficeWorld(const OfficeWorldOptions& options = {});

  // Advances the world to time `t` (seconds, non-decreasing) in one step.
  void StepTo(double t);

  // Every item: desks, keyboards, laptops, chairs, then people (inside the room).
  std::vector<WorldItem> Items() const;
  // Floor-plan extent of the room: [0, size.x] x [0, size.y].
  Eigen::Vector2d RoomSize() const;
  Eigen::Vector2d Door() const { return door_; }
  double time() const { return time_; }
  const OfficeWorldOptions& options() const { return options_; }

 private:
  struct Person {
    WorldItem item;
    Eigen::Vector2d goal;
    int desk = -1;  // desk it walks to / sits at
    double sit_until = 0;
  };
  OfficeWorldOptions options_;
  std::mt19937_64 rng_;
  std::vector<WorldItem> desks_, small_, chairs_;
  std::vector<Person> people_;
  Eigen::Vector2d door_{0.3, 0.3};
  double time_ = 0;
  bool started_ = false;
  double Unit();
};

}  // namespace vitrine::twin
