#pragma once
// A synthetic office observed by a fixed camera, as the detector + yaw + mapping
// stages would report it: desks (immovable), keyboards and laptops on them
// (partially movable, nudged now and then), chairs and people (movable; people
// walk between desks and the door and sit down). Drives TwinState end to end
// with a fake clock, for demos and for checking the schedule and statistics.
#include <string>
#include <vector>

#include "vitrine/twin/twin_state.h"

namespace vitrine::twin {

struct OfficeSimulationOptions {
  double duration_s = 3600;
  double frame_interval_s = 1.0;
  int desks = 4;
  int people = 3;
  double position_noise = 0.03;      // m, detector + mapping noise per observation
  double nudge_interval_s = 900;     // mean time between keyboard/laptop nudges
  double miss_probability = 0.02;    // an object is not detected in a frame
  unsigned seed = 1;
  void Check() const;
};

struct OfficeSimulationResult {
  int frames = 0;
  int observations = 0;
  int scheduled_updates[3] = {0, 0, 0};  // frames in which each mobility class was due
  std::map<std::string, int> changes;    // "added"/"moved"/"removed" per mobility: "moved:partially_movable"
};

// Runs the simulation into `twin` (its sink, if any, receives the changes).
OfficeSimulationResult RunOfficeSimulation(const OfficeSimulationOptions& options, TwinState& twin);

}  // namespace vitrine::twin
