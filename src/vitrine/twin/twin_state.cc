#include "vitrine/twin/twin_state.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "vitrine/core/error.h"

namespace vitrine::twin {
namespace {

double WrapDeg(double a) {
  a = std::fmod(a + 180.0, 360.0);
  if (a < 0) a += 360;
  return a - 180.0;
}

}  // namespace

Mobility ParseMobility(const std::string& name) {
  try {
    return detect::ParseMobility(name, "mobility");
  } catch (const InputError& e) {
    throw OptionsError(e.what());  // a name given as an option, not read from a file
  }
}

MobilityConfig::MobilityConfig() : MobilityConfig(FromClassConfig(detect::DefaultClassConfig())) {}

MobilityConfig MobilityConfig::FromClassConfig(const detect::ClassConfig& classes) {
  MobilityConfig c{Empty{}};
  for (const auto& k : classes.classes) c.class_mobility[k.name] = k.mobility;
  for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) {
    c.period_s[static_cast<int>(m)] = classes.UpdatePeriod(m);
  }
  return c;
}

const char* ChangeKindName(TwinChange::Kind k) {
  switch (k) {
    case TwinChange::Kind::kAdded: return "added";
    case TwinChange::Kind::kMoved: return "moved";
    case TwinChange::Kind::kRemoved: return "removed";
  }
  return "?";
}

Mobility MobilityConfig::MobilityOf(const std::string& object_class) const {
  const auto it = class_mobility.find(object_class);
  return it == class_mobility.end() ? unknown_class : it->second;
}

void MobilityConfig::Check() const {
  ProblemList p("mobility configuration");
  for (int i = 0; i < 3; ++i) {
    p.Require(std::isfinite(period_s[i]) && period_s[i] >= 0, fmt::format("period of {} must be >= 0 s", MobilityName(static_cast<Mobility>(i))));
  }
  p.ThrowIfAny();
}

MobilityConfig LoadMobilityConfig(const fs::path& path) {
  const std::string what = path.string();
  const std::string ext = path.extension().string();
  if (ext == ".yaml" || ext == ".yml") return MobilityConfig::FromClassConfig(detect::LoadClassConfig(path));
  MobilityConfig c;
  try {
    const auto j = nlohmann::json::parse(ReadFile(path));
    if (!j.is_object()) throw InputError(what, "expected a JSON object");
    if (j.contains("periods_s")) {
      for (const auto& [key, value] : j.at("periods_s").items()) {
        Mobility m;
        try {
          m = ParseMobility(key);
        } catch (const OptionsError& e) {
          throw InputError(what, e.what());
        }
        c.period_s[static_cast<int>(m)] = value.get<double>();
      }
    }
    if (j.contains("classes")) {
      for (const auto& [key, value] : j.at("classes").items()) {
        try {
          c.class_mobility[key] = ParseMobility(value.get<std::string>());
        } catch (const OptionsError& e) {
          throw InputError(what, fmt::format("class '{}': {}", key, e.what()));
        }
      }
    }
    if (j.contains("unknown_class")) {
      try {
        c.unknown_class = ParseMobility(j.at("unknown_class").get<std::string>());
      } catch (const OptionsError& e) {
        throw InputError(what, e.what());
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(what, fmt::format("malformed mobility configuration ({})", e.what()));
  }
  try {
    c.Check();
  } catch (const OptionsError& e) {
    throw InputError(what, e.what());
  }
  return c;
}

void TwinOptions::Check() const {
  mobility.Check();
  ProblemList p("twin options");
  p.Require(match_distance > 0, "match distance must be > 0");
  p.Require(move_threshold >= 0 && yaw_threshold_deg >= 0, "move thresholds must be >= 0");
  p.Require(max_missed >= 0, "max_missed must be >= 0");
  p.Require(smoothing > 0 && smoothing <= 1, "smoothing must be in (0, 1]");
  p.Require(use_radius >= 0 && max_frame_gap_s > 0, "use radius must be >= 0 and max frame gap > 0");
  p.Require(grid_cell > 0 && grid_cols > 0 && grid_rows > 0 && grid_cols * static_cast<long>(grid_rows) <= 16'000'000, "grid must have cells > 0 and at most 16M cells");
  p.ThrowIfAny();
}

TwinState::TwinState(const TwinOptions& options) : options_(options) {
  options_.Check();
  for (double& t : last_update_) t = -std::numeric_limits<double>::infinity();
  occupancy_.origin = options_.grid_origin;
  occupancy_.cell = options_.grid_cell;
  occupancy_.cols = options_.grid_cols;
  occupancy_.rows = options_.grid_rows;
  occupancy_.seconds.assign(static_cast<std::size_t>(occupancy_.cols) * occupancy_.rows, 0.0);
}

bool TwinState::IsDue(Mobility m, double t) const {
  const int i = static_cast<int>(m);
  if (!updated_[i]) return true;
  // A small tolerance so that frames exactly one period apart count as due despite rounding.
  return t - last_update_[i] >= options_.mobility.period_s[i] - 1e-6;
}

double TwinState::NextDue(Mobility m) const {
  const int i = static_cast<int>(m);
  return updated_[i] ? last_update_[i] + options_.mobility.period_s[i] : -std::numeric_limits<double>::infinity();
}

const TwinObject* TwinState::Find(int id) const {
  for (const auto& o : objects_)
    if (o.id == id) return &o;
  return nullptr;
}

void TwinState::UpdateStatistics(double dt) {
  if (dt <= 0) return;
  elapsed_ += dt;
  auto is_occupant = [&](const std::string& c) { return std::find(options_.occupant_classes.begin(), options_.occupant_classes.end(), c) != options_.occupant_classes.end(); };
  std::vector<Eigen::Vector2d> occupants;
  for (const auto& o : objects_)
    if (is_occupant(o.object_class)) occupants.push_back(o.position);
  for (auto& o : objects_) {
    o.observed_s += dt;
    if (is_occupant(o.object_class)) continue;
    for (const auto& p : occupants) {
      if ((p - o.position).norm() <= options_.use_radius) {
        o.in_use_s += dt;
        break;
      }
    }
  }
  for (const auto& p : occupants) {
    const int c = static_cast<int>(std::floor((p.x() - occupancy_.origin.x()) / occupancy_.cell));
    const int r = static_cast<int>(std::floor((p.y() - occupancy_.origin.y()) / occupancy_.cell));
    if (c >= 0 && r >= 0 && c < occupancy_.cols && r < occupancy_.rows) occupancy_.seconds[static_cast<std::size_t>(r) * occupancy_.cols + c] += dt;
  }
}

std::vector<TwinChange> TwinState::Update(const std::vector<Observation>& observations, double t, std::vector<int>* object_ids,
                                          const std::array<bool, 3>* observed) {
  if (object_ids) object_ids->assign(observations.size(), 0);
  if (!std::isfinite(t)) throw std::invalid_argument("TwinState::Update: time must be finite");
  if (has_frame_ && t < last_frame_) throw std::invalid_argument(fmt::format("TwinState::Update: time went back ({} < {})", t, last_frame_));
  // The state held since the previous frame accounts for the time in between.
  if (has_frame_) UpdateStatistics(std::min(t - last_frame_, options_.max_frame_gap_s));
  last_frame_ = t;
  has_frame_ = true;

  std::vector<TwinChange> changes;
  for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) {
    const int mi = static_cast<int>(m);
    if (!IsDue(m, t) || (observed && !(*observed)[mi])) continue;
    last_update_[mi] = t;
    updated_[mi] = true;
    std::vector<int> obs;
    for (int i = 0; i < static_cast<int>(observations.size()); ++i) {
      const Observation& o = observations[i];
      if (!o.position.allFinite()) continue;
      if (options_.mobility.MobilityOf(o.object_class) == m) obs.push_back(i);
    }
    std::vector<int> objs;
    for (int k = 0; k < static_cast<int>(objects_.size()); ++k)
      if (objects_[k].mobility == m) objs.push_back(k);
    // Greedy nearest-first association within the same class.
    struct Pair {
      double d;
      int obj, obs;
    };
    std::vector<Pair> pairs;
    for (int k : objs) {
      for (int i : obs) {
        if (objects_[k].object_class != observations[i].object_class) continue;
        const double d = (objects_[k].position - observations[i].position).norm();
        if (d <= options_.match_distance) pairs.push_back({d, k, i});
      }
    }
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d != b.d ? a.d < b.d : (a.obj != b.obj ? a.obj < b.obj : a.obs < b.obs); });
    std::vector<bool> obj_used(objects_.size(), false), obs_used(observations.size(), false);
    for (const Pair& p : pairs) {
      if (obj_used[p.obj] || obs_used[p.obs]) continue;
      obj_used[p.obj] = obs_used[p.obs] = true;
      TwinObject& o = objects_[p.obj];
      if (object_ids) (*object_ids)[p.obs] = o.id;
      const Observation& z = observations[p.obs];
      const Eigen::Vector2d before = o.position;
      o.position += options_.smoothing * (z.position - o.position);
      o.distance_moved += (o.position - before).norm();
      if (std::isfinite(z.yaw_deg)) o.yaw_deg = std::isfinite(o.yaw_deg) ? WrapDeg(o.yaw_deg + options_.smoothing * WrapDeg(z.yaw_deg - o.yaw_deg)) : WrapDeg(z.yaw_deg);
      o.last_seen = t;
      o.updates++;
      o.missed = 0;
      const bool moved = (o.position - o.published_position).norm() > options_.move_threshold;
      const bool turned = std::isfinite(o.yaw_deg) && (!std::isfinite(o.published_yaw_deg) || std::abs(WrapDeg(o.yaw_deg - o.published_yaw_deg)) > options_.yaw_threshold_deg);
      if (moved || turned) {
        if (moved) o.moves++;
        o.published_position = o.position;
        o.published_yaw_deg = o.yaw_deg;
        changes.push_back({TwinChange::Kind::kMoved, t, o});
      }
    }
    // Unseen objects of this class age; new observations become objects.
    std::vector<int> remove;
    for (int k : objs) {
      if (obj_used[k]) continue;
      if (++objects_[k].missed > options_.max_missed) remove.push_back(k);
    }
    for (int i : obs) {
      if (obs_used[i]) continue;
      const Observation& z = observations[i];
      TwinObject o;
      o.id = next_id_++;
      if (object_ids) (*object_ids)[i] = o.id;
      o.object_class = z.object_class;
      o.mobility = m;
      o.position = o.published_position = z.position;
      o.yaw_deg = o.published_yaw_deg = std::isfinite(z.yaw_deg) ? WrapDeg(z.yaw_deg) : z.yaw_deg;
      o.first_seen = o.last_seen = t;
      o.updates = 1;
      objects_.push_back(o);
      changes.push_back({TwinChange::Kind::kAdded, t, o});
    }
    std::sort(remove.rbegin(), remove.rend());
    for (int k : remove) {
      changes.push_back({TwinChange::Kind::kRemoved, t, objects_[k]});
      objects_.erase(objects_.begin() + k);
    }
  }
  if (sink_ && !changes.empty()) sink_->Publish(changes, t);
  return changes;
}

std::string TwinState::ToJson() const {
  nlohmann::json j;
  j["elapsed_s"] = elapsed_;
  for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) {
    const int i = static_cast<int>(m);
    nlohmann::json s = {{"period_s", options_.mobility.period_s[i]}};
    if (updated_[i]) {
      s["last_update"] = last_update_[i];
      s["next_due"] = NextDue(m);
    }
    j["schedule"][MobilityName(m)] = s;
  }
  j["objects"] = nlohmann::json::array();
  for (const auto& o : objects_) {
    nlohmann::json oj = {{"id", o.id},
                         {"class", o.object_class},
                         {"mobility", MobilityName(o.mobility)},
                         {"x", o.position.x()},
                         {"y", o.position.y()},
                         {"first_seen", o.first_seen},
                         {"last_seen", o.last_seen},
                         {"updates", o.updates},
                         {"moves", o.moves},
                         {"distance_moved_m", o.distance_moved},
                         {"observed_s", o.observed_s},
                         {"in_use_s", o.in_use_s},
                         {"utilisation", o.observed_s > 0 ? o.in_use_s / o.observed_s : 0.0}};
    oj["yaw_deg"] = std::isfinite(o.yaw_deg) ? nlohmann::json(o.yaw_deg) : nlohmann::json(nullptr);
    j["objects"].push_back(oj);
  }
  return j.dump(1);
}

}  // namespace vitrine::twin
