#include "vitrine/twin/office_world.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "vitrine/core/error.h"

namespace vitrine::twin {

void OfficeWorldOptions::Check() const {
  ProblemList p("office world options");
  p.Require(desks >= 1 && desks <= 64, "--desks must be in 1..64");
  p.Require(people >= 0 && people <= 64, "--people must be in 0..64");
  p.Require(nudge_interval_s > 0, "nudge interval must be > 0");
  p.Require(walking_speed > 0 && walking_speed < 10, "walking speed in (0, 10) m/s");
  p.ThrowIfAny();
}

OfficeWorld::OfficeWorld(const OfficeWorldOptions& options) : options_(options), rng_(options.seed) {
  options_.Check();
  int next_id = 1;
  // Desks in rows of two, 2 m apart along X and 3 m apart along Y; keyboard + laptop
  // on each (the user sits on the -Y side), chair in front.
  for (int d = 0; d < options_.desks; ++d) {
    const Eigen::Vector2d desk(1.5 + 2.0 * (d / 2), 1.5 + 3.0 * (d % 2));
    desks_.push_back({next_id++, "dining table", desk, 0});
    // Nobody puts a keyboard exactly square to the desk.
    small_.push_back({next_id++, "keyboard", desk + Eigen::Vector2d(-0.1, -0.2), (Unit() - 0.5) * 40});
    small_.push_back({next_id++, "laptop", desk + Eigen::Vector2d(0.45, 0.05), (Unit() - 0.5) * 40});
    chairs_.push_back({next_id++, "chair", desk + Eigen::Vector2d(0, -0.8), 0});
  }
  for (int i = 0; i < options_.people; ++i) {
    Person p;
    p.item = {next_id++, "person", door_, std::numeric_limits<double>::quiet_NaN()};
    p.desk = static_cast<int>(rng_() % options_.desks);
    p.goal = chairs_[p.desk].position;
    // People arrive one after another, not as a crowd.
    p.sit_until = 20.0 * i;
    people_.push_back(p);
  }
}

double OfficeWorld::Unit() { return std::uniform_real_distribution<double>(0, 1)(rng_); }

Eigen::Vector2d OfficeWorld::RoomSize() const {
  return {2.0 * ((options_.desks + 1) / 2) + 1.5, 6.5};
}

void OfficeWorld::StepTo(double t) {
  if (started_ && t < time_) throw std::invalid_argument("OfficeWorld::StepTo: time goes back");
  const double dt = started_ ? t - time_ : 0.0;
  started_ = true;
  time_ = t;
  if (dt <= 0) return;
  for (auto& item : small_) {
    if (Unit() < dt / options_.nudge_interval_s) {
      item.position += Eigen::Vector2d(Unit() - 0.5, Unit() - 0.5) * 0.3;
      item.yaw_deg += (Unit() - 0.5) * 30;
    }
  }
  for (auto& p : people_) {
    p.item.sitting = t < p.sit_until && p.item.position != door_;
    if (t < p.sit_until) {
      p.item.gait_phase = 0;
      continue;
    }
    const Eigen::Vector2d to_goal = p.goal - p.item.position;
    const double step = options_.walking_speed * dt;
    if (to_goal.norm() <= step) {
      p.item.position = p.goal;
      p.item.gait_phase = 0;
      if (p.desk >= 0 && (p.goal - chairs_[p.desk].position).norm() < 1.0) {
        // Sit for 5..30 min; the chair is pulled out a little.
        p.sit_until = t + 300 + Unit() * 1500;
        p.item.sitting = true;
        chairs_[p.desk].position = desks_[p.desk].position + Eigen::Vector2d(Unit() * 0.4 - 0.2, -0.7 - Unit() * 0.2);
        p.goal = chairs_[p.desk].position;
        p.item.position = p.goal;
        p.item.heading = Eigen::Vector2d::UnitY();  // facing the desk
        // Next: another desk, or the door.
        p.desk = Unit() < 0.7 ? static_cast<int>(rng_() % options_.desks) : -1;
        p.goal = p.desk >= 0 ? chairs_[p.desk].position : door_;
      } else if (p.desk < 0) {
        // At the door: out for a while, then back to some desk.
        p.sit_until = t + 60 + Unit() * 240;
        p.desk = static_cast<int>(rng_() % options_.desks);
        p.goal = chairs_[p.desk].position;
      }
    } else {
      p.item.heading = to_goal.normalized();
      p.item.position += p.item.heading * step;
      p.item.gait_phase += 2 * M_PI * step / 1.4;  // one gait cycle per 1.4 m
    }
    p.item.inside = !(p.item.position == door_ && t < p.sit_until);
  }
}

std::vector<WorldItem> OfficeWorld::Items() const {
  std::vector<WorldItem> out;
  out.insert(out.end(), desks_.begin(), desks_.end());
  out.insert(out.end(), small_.begin(), small_.end());
  for (const auto& c : chairs_) {
    WorldItem i = c;
    i.yaw_deg = std::numeric_limits<double>::quiet_NaN();
    out.push_back(i);
  }
  for (const auto& p : people_) {
    if (p.item.inside) out.push_back(p.item);
  }
  return out;
}

}  // namespace vitrine::twin
