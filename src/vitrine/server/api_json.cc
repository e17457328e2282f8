#include "vitrine/server/api_json.h"

#include <nlohmann/json.hpp>

namespace vitrine::server {
namespace {
using json = nlohmann::json;
std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }
json Vec(const Vec3& v) { return json::array({v.x, v.y, v.z}); }
}  // namespace

std::string MuseumToJson(const Museum& m) {
  return Dump({{"name", m.name},
               {"introduction", m.introduction},
               {"floor_plan_asset", m.floor_plan_asset},
               {"floor_plan_scale", m.floor_plan_scale},
               {"updated_at", m.updated_at}});
}

std::string ZoneToJson(const Zone& z) {
  json poly = json::array();
  for (const auto& p : z.polygon) poly.push_back({p[0], p[1]});
  return Dump({{"id", z.id}, {"name", z.name}, {"polygon", poly}, {"updated_at", z.updated_at}});
}

std::string ExhibitToJson(const Exhibit& e) {
  json j = {{"id", e.id},
            {"title", e.title},
            {"period", e.period},
            {"material", e.material},
            {"dimensions_m", Vec(e.dimensions_m)},
            {"facts", e.facts},
            {"background", e.background},
            {"craftsmanship", e.craftsmanship},
            {"media", e.media},
            {"model_asset", e.model_asset},
            {"position", Vec(e.position)},
            {"yaw_deg", e.yaw_deg},
            {"version", e.version},
            {"updated_at", e.updated_at}};
  j["zone_id"] = e.zone_id ? json(*e.zone_id) : json(nullptr);
  return Dump(j);
}

std::string AssetToJson(const Asset& a) {
  return Dump({{"id", a.id},
               {"name", a.name},
               {"media_type", a.media_type},
               {"size", a.size},
               {"created_at", a.created_at},
               {"url", "/api/v1/assets/" + a.id + "/content"}});
}

std::string TwinObjectToJson(const TwinObjectRow& o) {
  json j = {{"id", o.id},         {"class", o.object_class},     {"mobility", o.mobility},
            {"x", o.x},           {"y", o.y},                    {"first_seen", o.first_seen},
            {"last_seen", o.last_seen}, {"source", o.source}};
  j["yaw_deg"] = o.yaw_deg ? json(*o.yaw_deg) : json(nullptr);
  return Dump(j);
}

std::string UserToJson(const User& u) {
  return Dump({{"id", u.id}, {"name", u.name}, {"role", u.role}, {"created_at", u.created_at}});
}

std::string QuestionnaireToJson(const survey::Questionnaire& q) {
  json groups = json::array();
  for (const auto& g : q.groups) {
    json items = json::array();
    for (const auto& i : g.items) items.push_back({{"id", i.column}, {"text", i.text}});
    groups.push_back({{"name", g.name}, {"items", items}});
  }
  json labels = json::object();
  for (const auto& [score, label] : q.score_labels) labels[std::to_string(score)] = label;
  return Dump({{"title", q.title}, {"scale", {{"min", q.scale.min}, {"max", q.scale.max}}}, {"score_labels", labels},
               {"groups", groups}});
}

}  // namespace vitrine::server
