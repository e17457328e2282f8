#include "vitrine/twin/office_simulation.h"

#include <fmt/format.h>

#include <cmath>
#include <random>

#include "vitrine/core/error.h"

namespace vitrine::twin {

void OfficeSimulationOptions::Check() const {
  ProblemList p("office simulation options");
  p.Require(duration_s > 0 && frame_interval_s > 0, "duration and frame interval must be > 0");
  p.Require(duration_s / frame_interval_s <= 10'000'000, "at most 10 million frames");
  p.Require(desks >= 1 && desks <= 64 && people >= 0 && people <= 64, "desks in 1..64, people in 0..64");
  p.Require(position_noise >= 0 && nudge_interval_s > 0, "noise >= 0 and nudge interval > 0");
  p.Require(miss_probability >= 0 && miss_probability < 1, "miss probability in [0, 1)");
  p.ThrowIfAny();
}

OfficeSimulationResult RunOfficeSimulation(const OfficeSimulationOptions& o, TwinState& twin) {
  o.Check();
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0, o.position_noise);
  std::uniform_real_distribution<double> unit(0, 1);
  struct Item {
    std::string cls;
    Eigen::Vector2d pos;
    double yaw;
  };
  // Desks in two rows, 2 m apart; keyboard + laptop on each, a chair in front.
  std::vector<Item> fixed, small, chairs;
  for (int d = 0; d < o.desks; ++d) {
    const Eigen::Vector2d desk(1.5 + 2.0 * (d / 2), 1.5 + 3.0 * (d % 2));
    fixed.push_back({"dining table", desk, 0});
    small.push_back({"keyboard", desk + Eigen::Vector2d(0, -0.2), 0});
    small.push_back({"laptop", desk + Eigen::Vector2d(0.45, 0.05), 10});
    chairs.push_back({"chair", desk + Eigen::Vector2d(0, -0.8), 0});
  }
  const Eigen::Vector2d door(0.3, 0.3);
  struct Person {
    Eigen::Vector2d pos, goal;
    int desk = -1;       // desk it walks to / sits at
    double sit_until = 0;
    bool inside = true;
  };
  std::vector<Person> people(o.people);
  for (auto& p : people) {
    p.pos = door;
    p.desk = static_cast<int>(rng() % o.desks);
    p.goal = chairs[p.desk].pos;
  }
  OfficeSimulationResult result;
  const int frames = static_cast<int>(std::floor(o.duration_s / o.frame_interval_s)) + 1;
  const double speed = 1.0;  // m/s
  for (int f = 0; f < frames; ++f) {
    const double t = f * o.frame_interval_s;
    // World dynamics.
    for (auto& item : small) {
      if (unit(rng) < o.frame_interval_s / o.nudge_interval_s) item.pos += Eigen::Vector2d(unit(rng) - 0.5, unit(rng) - 0.5) * 0.3;
    }
    for (auto& p : people) {
      if (!p.inside) continue;
      if (t < p.sit_until) continue;
      const Eigen::Vector2d to_goal = p.goal - p.pos;
      const double step = speed * o.frame_interval_s;
      if (to_goal.norm() <= step) {
        p.pos = p.goal;
        if (p.desk >= 0 && (p.goal - chairs[p.desk].pos).norm() < 1.0) {
          // Sit for 5..30 min; the chair is pulled out a little.
          p.sit_until = t + 300 + unit(rng) * 1500;
          chairs[p.desk].pos = fixed[p.desk].pos + Eigen::Vector2d(unit(rng) * 0.4 - 0.2, -0.7 - unit(rng) * 0.2);
          p.goal = chairs[p.desk].pos;
          p.pos = p.goal;
          // Next: another desk, or the door.
          p.desk = unit(rng) < 0.7 ? static_cast<int>(rng() % o.desks) : -1;
          p.goal = p.desk >= 0 ? chairs[p.desk].pos : door;
        } else if (p.desk < 0) {
          p.desk = static_cast<int>(rng() % o.desks);
          p.goal = chairs[p.desk].pos;
        }
      } else {
        p.pos += to_goal.normalized() * step;
      }
    }
    // What the perception stages report this frame.
    std::vector<Observation> obs;
    auto observe = [&](const std::string& cls, const Eigen::Vector2d& pos, double yaw) {
      if (unit(rng) < o.miss_probability) return;
      obs.push_back({cls, pos + Eigen::Vector2d(noise(rng), noise(rng)), yaw + noise(rng) * 20, 0.9});
    };
    for (const auto& i : fixed) observe(i.cls, i.pos, i.yaw);
    for (const auto& i : small) observe(i.cls, i.pos, i.yaw);
    for (const auto& i : chairs) observe(i.cls, i.pos, std::numeric_limits<double>::quiet_NaN());
    for (const auto& p : people) observe("person", p.pos, std::numeric_limits<double>::quiet_NaN());
    for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) result.scheduled_updates[static_cast<int>(m)] += twin.IsDue(m, t);
    for (const auto& c : twin.Update(obs, t)) result.changes[fmt::format("{}:{}", ChangeKindName(c.kind), MobilityName(c.object.mobility))]++;
    result.frames++;
    result.observations += static_cast<int>(obs.size());
  }
  return result;
}

}  // namespace vitrine::twin
