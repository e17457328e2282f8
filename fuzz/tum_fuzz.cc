// TUM trajectories (core/trajectory_io).
#include "fuzz_util.h"
#include "vitrine/core/trajectory_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  const vitrine::Trajectory t = vitrine::ParseTumTrajectory(text, "fuzz.txt");
  // What the RGB-D readers do with it: interpolate at a time.
  if (!t.empty()) vitrine::PoseAt(t, t.front().timestamp + 0.5, 1.0);
})
