#include "vitrine/server/api.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>

#include "vitrine/server/api_json.h"
#include "vitrine/server/static_files.h"

namespace vitrine::server {
namespace {

using json = nlohmann::json;

std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

// ---- input validation: every problem names its field ----

[[noreturn]] void Bad(const std::string& field, const std::string& problem) {
  throw HttpError(400, fmt::format("{}: {}", field, problem), field);
}

json Body(const HttpRequest& req) {
  const std::string type = req.Header("content-type");
  if (!type.empty() && type.rfind("application/json", 0) != 0) {
    throw HttpError(415, "the body must be application/json, not " + type, "content-type");
  }
  json j;
  try {
    j = json::parse(req.body);
  } catch (const json::exception& e) {
    throw HttpError(400, fmt::format("body: malformed JSON ({})", e.what()), "body");
  }
  if (!j.is_object()) Bad("body", "must be a JSON object");
  return j;
}

// Refuses fields the endpoint does not know (typos would otherwise be silently ignored).
void OnlyFields(const json& j, std::initializer_list<const char*> known, const std::string& prefix = "") {
  for (const auto& [key, value] : j.items()) {
    bool ok = false;
    for (const char* k : known) ok = ok || key == k;
    if (!ok) Bad(prefix + key, "unknown field");
  }
}

bool ValidText(const std::string& s, bool multiline) {
  for (unsigned char c : s) {
    if (c < 0x20 && !(multiline && (c == '\n' || c == '\t' || c == '\r'))) return false;
    if (c == 0x7f) return false;
  }
  return true;
}

std::string Text(const json& j, const std::string& field, size_t max_length, bool required, bool multiline = false,
                 const std::string& prefix = "") {
  const std::string name = prefix + field;
  if (!j.contains(field) || j[field].is_null()) {
    if (required) Bad(name, "required");
    return {};
  }
  if (!j[field].is_string()) Bad(name, "must be a string");
  const std::string s = j[field].get<std::string>();
  if (required && s.empty()) Bad(name, "must not be empty");
  if (s.size() > max_length) Bad(name, fmt::format("at most {} bytes", max_length));
  if (!ValidText(s, multiline)) Bad(name, "control characters are not allowed");
  return s;
}

double Number(const json& j, const std::string& field, double lo, double hi, double fallback, bool required = false) {
  if (!j.contains(field) || j[field].is_null()) {
    if (required) Bad(field, "required");
    return fallback;
  }
  if (!j[field].is_number()) Bad(field, "must be a number");
  const double v = j[field].get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) Bad(field, fmt::format("must be within [{}, {}]", lo, hi));
  return v;
}

Vec3 Vector3(const json& j, const std::string& field, double lo, double hi) {
  if (!j.contains(field) || j[field].is_null()) return {};
  const json& a = j[field];
  if (!a.is_array() || a.size() != 3) Bad(field, "must be an array of 3 numbers");
  double v[3];
  for (int i = 0; i < 3; ++i) {
    const std::string name = fmt::format("{}[{}]", field, i);
    if (!a[i].is_number()) Bad(name, "must be a number");
    v[i] = a[i].get<double>();
    if (!std::isfinite(v[i]) || v[i] < lo || v[i] > hi) Bad(name, fmt::format("must be within [{}, {}]", lo, hi));
  }
  return {v[0], v[1], v[2]};
}

std::vector<std::string> TextList(const json& j, const std::string& field, size_t max_items, size_t max_length) {
  std::vector<std::string> out;
  if (!j.contains(field) || j[field].is_null()) return out;
  if (!j[field].is_array()) Bad(field, "must be an array of strings");
  if (j[field].size() > max_items) Bad(field, fmt::format("at most {} items", max_items));
  for (size_t i = 0; i < j[field].size(); ++i) {
    const std::string name = fmt::format("{}[{}]", field, i);
    const json& v = j[field][i];
    if (!v.is_string()) Bad(name, "must be a string");
    const std::string s = v.get<std::string>();
    if (s.size() > max_length) Bad(name, fmt::format("at most {} bytes", max_length));
    if (!ValidText(s, true)) Bad(name, "control characters are not allowed");
    out.push_back(s);
  }
  return out;
}

int64_t PathId(const HttpRequest& req) {
  const std::string& s = req.params.at("id");
  int64_t v = 0;
  if (s.empty() || s.size() > 18 || s.find_first_not_of("0123456789") != std::string::npos || (v = std::stoll(s)) <= 0) {
    throw HttpError(400, "id: must be a positive integer", "id");
  }
  return v;
}

std::string AssetId(const std::string& s, const std::string& field) {
  if (s.size() != 64 || s.find_first_not_of("0123456789abcdef") != std::string::npos) {
    Bad(field, "must be an asset id (64 lower-case hex digits)");
  }
  return s;
}

HttpResponse NoContent() {
  HttpResponse r;
  r.status = 204;
  r.content_type.clear();
  return r;
}

// Visit tokens per client and hour (bounded memory: at most kMaxClients addresses tracked).
class VisitLimiter {
 public:
  explicit VisitLimiter(int per_hour) : per_hour_(per_hour) {}
  bool Allow(const std::string& client, double now) {
    std::lock_guard lock(mutex_);
    if (times_.size() > 10000) times_.clear();
    auto& t = times_[client];
    while (!t.empty() && t.front() <= now - 3600) t.pop_front();
    if (static_cast<int>(t.size()) >= per_hour_) return false;
    t.push_back(now);
    return true;
  }

 private:
  int per_hour_;
  std::mutex mutex_;
  std::map<std::string, std::deque<double>> times_;
};

struct Api {
  ApiContext c;
  VisitLimiter visits;
  double started = 0;

  explicit Api(ApiContext context) : c(std::move(context)), visits(c.max_visits_per_hour) { started = c.now(); }

  // The caller's principal; 401 without a valid token, 403 below `role`.
  Principal Require(const HttpRequest& req, Role role) const {
    const std::string header = req.Header("authorization");
    if (header.empty()) throw HttpError(401, "authorization: a bearer token is required", "authorization");
    constexpr std::string_view scheme = "Bearer ";
    if (header.size() <= scheme.size() || header.compare(0, scheme.size(), scheme) != 0) {
      throw HttpError(401, "authorization: must be 'Bearer <token>'", "authorization");
    }
    const auto p = c.auth->Authenticate(header.substr(scheme.size()), c.now());
    if (!p) throw HttpError(401, "authorization: unknown or expired token", "authorization");
    if (p->role < role) {
      throw HttpError(403, fmt::format("authorization: needs the {} role, the token has {}", RoleName(role), RoleName(p->role)),
                      "authorization");
    }
    return *p;
  }

  void PublishExhibit(const Exhibit& e) const {
    if (c.hub) c.hub->Publish({{fmt::format("exhibit/{}", e.id), ExhibitToJson(e), false}});
  }

  // ---- museum, zones ----

  Zone ZoneFrom(const json& j) const {
    OnlyFields(j, {"id", "name", "polygon", "updated_at"});
    Zone z;
    z.name = Text(j, "name", 200, true);
    if (!j.contains("polygon") || !j["polygon"].is_array()) Bad("polygon", "required: an array of [x, y] points");
    const json& poly = j["polygon"];
    if (poly.size() < 3 || poly.size() > 1000) Bad("polygon", "needs 3-1000 points");
    for (size_t i = 0; i < poly.size(); ++i) {
      const std::string name = fmt::format("polygon[{}]", i);
      const json& p = poly[i];
      if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number()) Bad(name, "must be [x, y]");
      const double x = p[0].get<double>(), y = p[1].get<double>();
      if (!std::isfinite(x) || !std::isfinite(y) || std::abs(x) > 1e5 || std::abs(y) > 1e5) {
        Bad(name, "coordinates must be finite metres within ±100 km");
      }
      z.polygon.push_back({x, y});
    }
    return z;
  }

  Exhibit ExhibitFrom(const json& j) const {
    OnlyFields(j, {"id", "title", "period", "material", "dimensions_m", "facts", "background", "craftsmanship", "media",
                   "model_asset", "zone_id", "position", "yaw_deg", "version", "updated_at"});
    Exhibit e;
    e.title = Text(j, "title", 300, true);
    e.period = Text(j, "period", 200, false);
    e.material = Text(j, "material", 200, false);
    e.dimensions_m = Vector3(j, "dimensions_m", 0, 1000);
    e.facts = TextList(j, "facts", 100, 2000);
    e.background = Text(j, "background", 100000, false, true);
    e.craftsmanship = Text(j, "craftsmanship", 100000, false, true);
    e.media = TextList(j, "media", 100, 64);
    for (size_t i = 0; i < e.media.size(); ++i) {
      const std::string field = fmt::format("media[{}]", i);
      if (!c.store->AssetExists(AssetId(e.media[i], field))) Bad(field, "no such asset");
    }
    e.model_asset = Text(j, "model_asset", 64, false);
    if (!e.model_asset.empty() && !c.store->AssetExists(AssetId(e.model_asset, "model_asset"))) {
      Bad("model_asset", "no such asset");
    }
    if (j.contains("zone_id") && !j["zone_id"].is_null()) {
      if (!j["zone_id"].is_number_integer()) Bad("zone_id", "must be an integer or null");
      e.zone_id = j["zone_id"].get<int64_t>();
      if (!c.store->GetZone(*e.zone_id)) Bad("zone_id", "no such zone");
    }
    e.position = Vector3(j, "position", -1e5, 1e5);
    e.yaw_deg = Number(j, "yaw_deg", -360, 360, 0);
    return e;
  }

  int64_t ExpectedVersion(const json& j) const {
    if (!j.contains("version") || j["version"].is_null()) return -1;
    if (!j["version"].is_number_integer() || j["version"].get<int64_t>() < 1) Bad("version", "must be an integer >= 1");
    return j["version"].get<int64_t>();
  }

  // ---- assets ----

  HttpResponse AssetContent(const HttpRequest& req) const {
    const std::string id = req.params.at("id");
    if (id.size() != 64 || id.find_first_not_of("0123456789abcdef") != std::string::npos) {
      throw HttpError(404, "id: no such asset", "id");
    }
    const auto asset = c.store->GetAsset(id);
    if (!asset) throw HttpError(404, "id: no such asset", "id");
    const auto path = c.store->AssetPath(id);
    const std::string etag = "\"" + id + "\"";
    HttpResponse r;
    r.headers = {{"ETag", etag}, {"Accept-Ranges", "bytes"}, {"Cache-Control", "public, max-age=31536000, immutable"}};
    if (EtagMatches(req.Header("if-none-match"), etag)) {
      r.status = 304;
      r.content_type.clear();
      return r;
    }
    r.content_type = asset->media_type;
    const uint64_t size = static_cast<uint64_t>(asset->size);
    const std::string range_header = req.Header("range");
    // If-Range with another tag: the whole resource.
    const std::string if_range = req.Header("if-range");
    if (!range_header.empty() && (if_range.empty() || EtagMatches(if_range, etag))) {
      bool unsatisfiable = false;
      const auto range = ParseByteRange(range_header, size, &unsatisfiable);
      if (unsatisfiable) {
        HttpResponse e = ErrorResponse(416, fmt::format("range: outside the {} bytes of the asset", size), "range");
        e.headers = {{"Content-Range", fmt::format("bytes */{}", size)}};
        return e;
      }
      if (range) {
        std::ifstream in(path, std::ios::binary);
        const uint64_t n = range->last - range->first + 1;
        r.body.resize(n);
        in.seekg(static_cast<std::streamoff>(range->first));
        in.read(r.body.data(), static_cast<std::streamsize>(n));
        if (!in) throw StoreError(fmt::format("asset {}: cannot read bytes {}-{}", id, range->first, range->last));
        r.status = 206;
        r.headers.push_back({"Content-Range", fmt::format("bytes {}-{}/{}", range->first, range->last, size)});
        return r;
      }
    }
    r.file = path;
    r.file_size = size;
    return r;
  }

  // ---- survey ----

  std::string SurveyAnswers(const json& j) const {
    OnlyFields(j, {"answers", "demographics"});
    if (!j.contains("answers") || !j["answers"].is_object()) Bad("answers", "required: an object of item -> score");
    std::set<std::string> items;
    for (const auto* item : c.questionnaire.AllItems()) items.insert(item->column);
    json out = json::object();
    for (const auto& [key, value] : j["answers"].items()) {
      const std::string field = "answers." + key;
      if (!items.count(key)) Bad(field, "not an item of the questionnaire");
      if (!value.is_number_integer()) Bad(field, "must be an integer score");
      const int64_t v = value.get<int64_t>();
      if (v < c.questionnaire.scale.min || v > c.questionnaire.scale.max) {
        Bad(field, fmt::format("must be within {}-{}", c.questionnaire.scale.min, c.questionnaire.scale.max));
      }
      out[key] = v;
    }
    if (out.empty()) Bad("answers", "needs at least one answer");
    if (j.contains("demographics")) {
      const json& d = j["demographics"];
      if (!d.is_object()) Bad("demographics", "must be an object");
      OnlyFields(d, {"age", "sex", "stage"}, "demographics.");
      if (d.contains("age") && !d["age"].is_null()) {
        if (!d["age"].is_number_integer() || d["age"].get<int64_t>() < 1 || d["age"].get<int64_t>() > 130) {
          Bad("demographics.age", "must be an integer 1-130");
        }
        out["age"] = d["age"];
      }
      const std::string sex = Text(d, "sex", 32, false, false, "demographics.");
      if (!sex.empty()) out["sex"] = sex;
      const std::string stage = Text(d, "stage", 64, false, false, "demographics.");
      if (!stage.empty()) out["stage"] = stage;
    }
    return Dump(out);
  }
};

}  // namespace

std::string DetectMediaType(const std::string& content) {
  const auto starts = [&](std::string_view magic, size_t at = 0) {
    return content.size() >= at + magic.size() && std::string_view(content).substr(at, magic.size()) == magic;
  };
  const auto u32 = [&](size_t at) {
    uint32_t v = 0;
    for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(content[at + i]);
    return v;
  };
  if (starts("glTF") && content.size() >= 20 && u32(4) == 2 && u32(8) == content.size()) return "model/gltf-binary";
  if (starts("ply\n") || starts("ply\r\n")) {
    const size_t format = content.find("format ");
    if (format != std::string::npos && format < 16) return "application/x-ply";
  }
  if (starts("\x89PNG\r\n\x1a\n")) return "image/png";
  if (starts("\xff\xd8\xff")) return "image/jpeg";
  if (starts("RIFF") && starts("WEBP", 8)) return "image/webp";
  if (starts("ftyp", 4) && content.size() >= 12) return "video/mp4";
  return "";
}

std::shared_ptr<Router> MakeApiRouter(ApiContext context) {
  if (!context.store || !context.auth) throw OptionsError("the API needs a store and an auth service");
  if (!context.now) {
    context.now = [] {
      return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    };
  }
  if (context.questionnaire.groups.empty()) context.questionnaire = survey::SampleQuestionnaire();
  auto api = std::make_shared<Api>(std::move(context));
  auto router = std::make_shared<Router>();
  Router& r = *router;
  const std::string v1 = "/api/v1";

  r.Add("GET", v1 + "/health", [api](HttpRequest&) {
    json j = {{"status", "ok"},
              {"schema_version", api->c.store->schema_version()},
              {"uptime_s", api->c.now() - api->started},
              {"stream_seq", api->c.hub ? api->c.hub->sequence() : 0},
              {"clients", api->c.hub ? api->c.hub->counters().clients : 0}};
    return JsonResponse(200, Dump(j));
  });

  // Prometheus text exposition (counts and latencies only: no names, tokens or content).
  r.Add("GET", "/metrics", [api](HttpRequest&) {
    if (!api->c.metrics) throw HttpError(404, "metrics are not collected by this server", "");
    HttpResponse res;
    res.content_type = "text/plain; version=0.0.4; charset=utf-8";
    const double now = api->c.now();
    res.body = api->c.metrics->Exposition(api->c.hub ? api->c.hub->counters() : StreamHub::Counters{}, now - api->started, now);
    return res;
  });

  // ---- auth ----
  r.Add("POST", v1 + "/auth/login", [api](HttpRequest& req) {
    const json j = Body(req);
    OnlyFields(j, {"name", "password"});
    const std::string name = Text(j, "name", 64, true);
    const std::string password = Text(j, "password", 1024, true);
    try {
      const IssuedToken t = api->c.auth->Login(name, password, req.remote, api->c.now());
      return JsonResponse(200, Dump({{"token", t.token}, {"role", RoleName(t.role)}, {"expires_at", t.expires_at}}));
    } catch (const LoginError& e) {
      if (e.retry_after_s() > 0) {
        HttpResponse resp = ErrorResponse(429, e.what(), "name");
        resp.headers.push_back({"Retry-After", std::to_string(static_cast<int>(std::ceil(e.retry_after_s())))});
        return resp;
      }
      return ErrorResponse(401, e.what(), "password");
    }
  });
  r.Add("POST", v1 + "/auth/logout", [api](HttpRequest& req) {
    api->Require(req, Role::kVisitor);
    api->c.auth->Logout(req.Header("authorization").substr(7));
    return NoContent();
  });
  r.Add("GET", v1 + "/auth/me", [api](HttpRequest& req) {
    const Principal p = api->Require(req, Role::kVisitor);
    json j = {{"role", RoleName(p.role)}, {"expires_at", p.expires_at}};
    j["name"] = p.user_id ? json(p.user_name) : json(nullptr);
    return JsonResponse(200, Dump(j));
  });
  r.Add("POST", v1 + "/visits", [api](HttpRequest& req) {
    if (!req.body.empty()) {
      const json j = Body(req);
      OnlyFields(j, {});
    }
    const double now = api->c.now();
    if (!api->visits.Allow(req.remote, now)) {
      HttpResponse resp = ErrorResponse(429, "too many visits from this address; try again later", "client");
      resp.headers.push_back({"Retry-After", "3600"});
      return resp;
    }
    const IssuedToken t = api->c.auth->CreateVisit(now);
    return JsonResponse(201, Dump({{"token", t.token}, {"role", "visitor"}, {"expires_at", t.expires_at}}));
  });

  // ---- users (admin) ----
  r.Add("GET", v1 + "/users", [api](HttpRequest& req) {
    api->Require(req, Role::kAdmin);
    json list = json::array();
    for (const User& u : api->c.store->ListUsers()) list.push_back(json::parse(UserToJson(u)));
    return JsonResponse(200, Dump({{"users", list}}));
  });
  r.Add("POST", v1 + "/users", [api](HttpRequest& req) {
    api->Require(req, Role::kAdmin);
    const json j = Body(req);
    OnlyFields(j, {"name", "password", "role"});
    const std::string name = Text(j, "name", 64, true);
    const std::string password = Text(j, "password", 1024, true);
    const auto role = ParseRole(Text(j, "role", 16, true));
    if (!role) Bad("role", "must be visitor, curator or admin");
    if (api->c.store->FindUser(name)) throw HttpError(409, "name: a user of that name exists", "name");
    const int64_t id = api->c.auth->CreateUser(name, password, *role);
    HttpResponse resp = JsonResponse(201, UserToJson(*api->c.store->GetUser(id)));
    resp.headers.push_back({"Location", fmt::format("/api/v1/users/{}", id)});
    return resp;
  });

  // ---- museum ----
  r.Add("GET", v1 + "/museum", [api](HttpRequest&) { return JsonResponse(200, MuseumToJson(api->c.store->GetMuseum())); });
  r.Add("PUT", v1 + "/museum", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    const json j = Body(req);
    OnlyFields(j, {"name", "introduction", "floor_plan_asset", "floor_plan_scale", "updated_at"});
    Museum m;
    m.name = Text(j, "name", 300, true);
    m.introduction = Text(j, "introduction", 100000, false, true);
    m.floor_plan_asset = Text(j, "floor_plan_asset", 64, false);
    if (!m.floor_plan_asset.empty() && !api->c.store->AssetExists(AssetId(m.floor_plan_asset, "floor_plan_asset"))) {
      Bad("floor_plan_asset", "no such asset");
    }
    m.floor_plan_scale = Number(j, "floor_plan_scale", 0, 1000, 0);
    api->c.store->SetMuseum(m);
    return JsonResponse(200, MuseumToJson(api->c.store->GetMuseum()));
  });

  // ---- zones ----
  r.Add("GET", v1 + "/zones", [api](HttpRequest&) {
    json list = json::array();
    for (const Zone& z : api->c.store->ListZones()) list.push_back(json::parse(ZoneToJson(z)));
    return JsonResponse(200, Dump({{"zones", list}}));
  });
  r.Add("POST", v1 + "/zones", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    const Zone z = api->ZoneFrom(Body(req));
    const int64_t id = api->c.store->InsertZone(z);
    HttpResponse resp = JsonResponse(201, ZoneToJson(*api->c.store->GetZone(id)));
    resp.headers.push_back({"Location", fmt::format("/api/v1/zones/{}", id)});
    return resp;
  });
  r.Add("GET", v1 + "/zones/{id}", [api](HttpRequest& req) {
    const auto z = api->c.store->GetZone(PathId(req));
    if (!z) throw HttpError(404, "id: no such zone", "id");
    return JsonResponse(200, ZoneToJson(*z));
  });
  r.Add("PUT", v1 + "/zones/{id}", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    Zone z = api->ZoneFrom(Body(req));
    z.id = PathId(req);
    if (!api->c.store->UpdateZone(z)) throw HttpError(404, "id: no such zone", "id");
    return JsonResponse(200, ZoneToJson(*api->c.store->GetZone(z.id)));
  });
  r.Add("DELETE", v1 + "/zones/{id}", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    if (!api->c.store->DeleteZone(PathId(req))) throw HttpError(404, "id: no such zone", "id");
    return NoContent();
  });

  // ---- exhibits ----
  r.Add("GET", v1 + "/exhibits", [api](HttpRequest& req) {
    std::optional<int64_t> zone;
    if (const auto it = req.query.find("zone"); it != req.query.end()) {
      if (it->second.empty() || it->second.size() > 18 || it->second.find_first_not_of("0123456789") != std::string::npos) {
        Bad("zone", "must be a zone id");
      }
      zone = std::stoll(it->second);
    }
    std::string out = "{\"exhibits\":[";
    bool first = true;
    for (const Exhibit& e : api->c.store->ListExhibits()) {
      if (zone && e.zone_id != zone) continue;
      if (!first) out += ',';
      first = false;
      out += ExhibitToJson(e);
    }
    out += "]}";
    return JsonResponse(200, out);
  });
  r.Add("POST", v1 + "/exhibits", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    const Exhibit e = api->ExhibitFrom(Body(req));
    const int64_t id = api->c.store->InsertExhibit(e);
    const Exhibit stored = *api->c.store->GetExhibit(id);
    api->PublishExhibit(stored);
    HttpResponse resp = JsonResponse(201, ExhibitToJson(stored));
    resp.headers.push_back({"Location", fmt::format("/api/v1/exhibits/{}", id)});
    return resp;
  });
  r.Add("GET", v1 + "/exhibits/{id}", [api](HttpRequest& req) {
    const auto e = api->c.store->GetExhibit(PathId(req));
    if (!e) throw HttpError(404, "id: no such exhibit", "id");
    return JsonResponse(200, ExhibitToJson(*e));
  });
  r.Add("PUT", v1 + "/exhibits/{id}", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    const json j = Body(req);
    Exhibit e = api->ExhibitFrom(j);
    e.id = PathId(req);
    const int64_t expected = api->ExpectedVersion(j);
    if (!api->c.store->UpdateExhibit(e, expected)) {
      if (!api->c.store->GetExhibit(e.id)) throw HttpError(404, "id: no such exhibit", "id");
      throw HttpError(409, "version: the exhibit was changed meanwhile; reload it", "version");
    }
    const Exhibit stored = *api->c.store->GetExhibit(e.id);
    api->PublishExhibit(stored);
    return JsonResponse(200, ExhibitToJson(stored));
  });
  r.Add("DELETE", v1 + "/exhibits/{id}", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    const int64_t id = PathId(req);
    if (!api->c.store->DeleteExhibit(id)) throw HttpError(404, "id: no such exhibit", "id");
    if (api->c.hub) api->c.hub->Publish({{fmt::format("exhibit/{}", id), "", true}});
    return NoContent();
  });

  // ---- assets ----
  r.Add("GET", v1 + "/assets", [api](HttpRequest&) {
    json list = json::array();
    for (const Asset& a : api->c.store->ListAssets()) list.push_back(json::parse(AssetToJson(a)));
    return JsonResponse(200, Dump({{"assets", list}}));
  });
  r.Add("POST", v1 + "/assets", [api](HttpRequest& req) {
    const Principal p = api->Require(req, Role::kCurator);
    const auto name_it = req.query.find("name");
    if (name_it == req.query.end() || name_it->second.empty()) Bad("name", "required (?name=file.glb)");
    const std::string& name = name_it->second;
    if (name.size() > 255 || !ValidText(name, false) || name.find('/') != std::string::npos) {
      Bad("name", "1-255 characters without '/' or control characters");
    }
    if (req.body.empty()) Bad("body", "the file is empty");
    const std::string type = DetectMediaType(req.body);
    if (type.empty()) {
      throw HttpError(415, "body: not a glb, PLY, PNG, JPEG, WebP or MP4 file (judged by its content)", "body");
    }
    const Asset a = api->c.store->AddAsset(req.body, name, type, p.user_id.value_or(0));
    HttpResponse resp = JsonResponse(201, AssetToJson(a));
    resp.headers.push_back({"Location", fmt::format("/api/v1/assets/{}", a.id)});
    return resp;
  });
  r.Add("GET", v1 + "/assets/{id}", [api](HttpRequest& req) {
    const std::string& id = req.params.at("id");
    const auto a = id.size() == 64 ? api->c.store->GetAsset(id) : std::nullopt;
    if (!a) throw HttpError(404, "id: no such asset", "id");
    return JsonResponse(200, AssetToJson(*a));
  });
  r.Add("GET", v1 + "/assets/{id}/content", [api](HttpRequest& req) { return api->AssetContent(req); });

  // ---- twin ----
  r.Add("GET", v1 + "/twin/objects", [api](HttpRequest& req) {
    api->Require(req, Role::kVisitor);
    std::string out = fmt::format("{{\"seq\":{},\"objects\":[", api->c.hub ? api->c.hub->sequence() : 0);
    bool first = true;
    for (const TwinObjectRow& o : api->c.store->ListTwinObjects()) {
      if (!first) out += ',';
      first = false;
      out += TwinObjectToJson(o);
    }
    out += "]}";
    return JsonResponse(200, out);
  });
  r.Add("GET", v1 + "/twin/objects/{id}", [api](HttpRequest& req) {
    api->Require(req, Role::kVisitor);
    const auto o = api->c.store->GetTwinObject(fmt::format("twin/{}", PathId(req)));
    if (!o) throw HttpError(404, "id: no such twin object", "id");
    return JsonResponse(200, TwinObjectToJson(*o));
  });

  // ---- survey ----
  r.Add("GET", v1 + "/survey/questionnaire", [api](HttpRequest&) {
    return JsonResponse(200, QuestionnaireToJson(api->c.questionnaire));
  });
  r.Add("POST", v1 + "/survey/responses", [api](HttpRequest& req) {
    const Principal p = api->Require(req, Role::kVisitor);
    const std::string answers = api->SurveyAnswers(Body(req));
    if (!api->c.store->InsertSurveyResponse(p.token_id, answers)) {
      throw HttpError(409, "authorization: this visit has submitted its response already", "authorization");
    }
    return JsonResponse(201, Dump({{"status", "recorded"}}));
  });
  r.Add("GET", v1 + "/survey/responses", [api](HttpRequest& req) {
    api->Require(req, Role::kCurator);
    json list = json::array();
    for (const SurveyResponse& s : api->c.store->ListSurveyResponses()) {
      list.push_back({{"id", s.id}, {"answers", json::parse(s.answers_json)}, {"created_at", s.created_at}});
    }
    return JsonResponse(200, Dump({{"responses", list}}));
  });

  // Everything else: the web root (GET/HEAD), or JSON 404s under /api.
  r.SetFallback([api](HttpRequest& req) {
    if (req.path == "/api" || req.path.rfind("/api/", 0) == 0) {
      return ErrorResponse(404, "no such resource: " + req.path, "path");
    }
    return ServeStaticFile(api->c.web_root, req);
  });
  return router;
}

}  // namespace vitrine::server
