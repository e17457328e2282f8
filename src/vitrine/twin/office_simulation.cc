#include "vitrine/twin/office_simulation.h"

#include <fmt/format.h>

#include <cmath>
#include <random>

#include "vitrine/core/error.h"
#include "vitrine/twin/office_world.h"

namespace vitrine::twin {

void OfficeSimulationOptions::Check() const {
  ProblemList p("office simulation options");
  p.Require(std::isfinite(duration_s) && duration_s > 0, "--duration must be > 0");
  p.Require(std::isfinite(frame_interval_s) && frame_interval_s > 0, "--frame-interval must be > 0");
  p.Require(duration_s / frame_interval_s <= 10'000'000, "--duration / --frame-interval: at most 10 million frames");
  p.Require(desks >= 1 && desks <= 64, "--desks must be in 1..64");
  p.Require(people >= 0 && people <= 64, "--people must be in 0..64");
  p.Require(position_noise >= 0 && nudge_interval_s > 0, "noise >= 0 and nudge interval > 0");
  p.Require(miss_probability >= 0 && miss_probability < 1, "miss probability in [0, 1)");
  p.ThrowIfAny();
}

OfficeSimulationResult RunOfficeSimulation(const OfficeSimulationOptions& o, TwinState& twin) {
  o.Check();
  OfficeWorldOptions wo;
  wo.desks = o.desks;
  wo.people = o.people;
  wo.nudge_interval_s = o.nudge_interval_s;
  wo.seed = o.seed;
  OfficeWorld world(wo);
  // Perception noise has its own stream, so the world is the same with and without it.
  std::mt19937_64 rng(o.seed ^ 0x6f627365727665ULL);
  std::normal_distribution<double> noise(0, o.position_noise);
  std::uniform_real_distribution<double> unit(0, 1);
  OfficeSimulationResult result;
  const int frames = static_cast<int>(std::floor(o.duration_s / o.frame_interval_s)) + 1;
  for (int f = 0; f < frames; ++f) {
    const double t = f * o.frame_interval_s;
    world.StepTo(t);
    // What the perception stages would report this frame.
    std::vector<Observation> obs;
    for (const WorldItem& i : world.Items()) {
      if (unit(rng) < o.miss_probability) continue;
      const double yaw = std::isnan(i.yaw_deg) ? i.yaw_deg : i.yaw_deg + noise(rng) * 20;
      obs.push_back({i.object_class, i.position + Eigen::Vector2d(noise(rng), noise(rng)), yaw, 0.9});
    }
    for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) result.scheduled_updates[static_cast<int>(m)] += twin.IsDue(m, t);
    for (const auto& c : twin.Update(obs, t)) result.changes[fmt::format("{}:{}", ChangeKindName(c.kind), MobilityName(c.object.mobility))]++;
    result.frames++;
    result.observations += static_cast<int>(obs.size());
  }
  return result;
}

}  // namespace vitrine::twin
