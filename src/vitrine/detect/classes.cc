#include "vitrine/detect/classes.h"

#include <fmt/format.h>

#include <yaml-cpp/yaml.h>

#include <optional>
#include <set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/yaml_input.h"

namespace vitrine::detect {

const char* MobilityName(Mobility m) {
  switch (m) {
    case Mobility::kMovable: return "movable";
    case Mobility::kPartiallyMovable: return "partially_movable";
    case Mobility::kImmovable: return "immovable";
  }
  return "?";
}

Mobility ParseMobility(const std::string& name, const std::string& where) {
  if (name == "movable") return Mobility::kMovable;
  if (name == "partially_movable" || name == "partially movable" || name == "partial") return Mobility::kPartiallyMovable;
  if (name == "immovable" || name == "static") return Mobility::kImmovable;
  throw InputError(where, fmt::format("unknown mobility \"{}\" (movable, partially_movable, immovable)", name));
}

const eval::CocoCategory* FindCocoCategory(const std::string& name) {
  static const std::vector<std::pair<std::string, std::string>> kAliases = {
      {"sofa", "couch"}, {"tvmonitor", "tv"}, {"diningtable", "dining table"}, {"pottedplant", "potted plant"},
      {"motorbike", "motorcycle"}, {"aeroplane", "airplane"}};
  std::string n = name;
  for (const auto& [a, coco] : kAliases)
    if (n == a) n = coco;
  for (const auto& c : eval::Coco80Categories())
    if (c.name == n) return &c;
  return nullptr;
}

const InterestClass* ClassConfig::Find(int id) const {
  for (const auto& c : classes)
    if (c.category_id == id) return &c;
  return nullptr;
}

double ClassConfig::UpdatePeriod(Mobility m) const {
  switch (m) {
    case Mobility::kMovable: return movable_period_s;
    case Mobility::kPartiallyMovable: return partially_movable_period_s;
    case Mobility::kImmovable: return immovable_period_s;
  }
  return 0;
}

std::vector<int> ClassConfig::CategoryIds() const {
  std::vector<int> ids;
  for (const auto& c : classes) ids.push_back(c.category_id);
  return ids;
}

std::vector<int> ClassConfig::ClassIndices(const std::vector<eval::CocoCategory>& model) const {
  std::vector<int> idx;
  for (const auto& c : classes)
    for (size_t i = 0; i < model.size(); ++i)
      if (model[i].id == c.category_id) idx.push_back(static_cast<int>(i));
  return idx;
}

void ClassConfig::Check() const {
  ProblemList p("class configuration");
  p.Require(!classes.empty(), "no classes");
  std::set<int> ids;
  for (const auto& c : classes) p.Require(ids.insert(c.category_id).second, fmt::format("class {} listed twice", c.name));
  p.Require(movable_period_s >= 0 && partially_movable_period_s >= 0 && immovable_period_s >= 0,
            "update periods must be >= 0");
  p.ThrowIfAny();
}

std::filesystem::path ShippedClassConfigPath() {
  return std::filesystem::path(VITRINE_SOURCE_DIR) / "data" / "detect" / "office_classes.yaml";
}

ClassConfig LoadClassConfigOrDefault(const std::filesystem::path& path) {
  if (!path.empty()) return LoadClassConfig(path);
  std::error_code ec;
  if (std::filesystem::is_regular_file(ShippedClassConfigPath(), ec)) return LoadClassConfig(ShippedClassConfigPath());
  return DefaultClassConfig();
}

ClassConfig DefaultClassConfig() {
  ClassConfig cfg;
  auto add = [&](const char* name, const char* label, Mobility m) {
    const eval::CocoCategory* c = FindCocoCategory(name);
    cfg.classes.push_back({c->id, c->name, label, m});
  };
  add("person", "person", Mobility::kMovable);
  add("chair", "chair", Mobility::kMovable);
  add("keyboard", "keyboard", Mobility::kPartiallyMovable);
  add("laptop", "laptop", Mobility::kPartiallyMovable);
  add("tv", "monitor", Mobility::kPartiallyMovable);
  add("mouse", "mouse", Mobility::kPartiallyMovable);
  add("dining table", "desk", Mobility::kImmovable);
  add("refrigerator", "refrigerator", Mobility::kImmovable);
  add("couch", "couch", Mobility::kImmovable);
  return cfg;
}

ClassConfig LoadClassConfig(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::string ext = path.extension().string();
  if (ext != ".json" && ext != ".yaml" && ext != ".yml")
    throw InputError(name, "class configuration must be .yaml, .yml or .json");
  return ParseClassConfig(ReadFile(path), name, ext == ".json");
}

namespace {
ClassConfig ReadClassConfig(const YAML::Node& root, const std::string& name);
}  // namespace

ClassConfig ParseClassConfig(std::string text, const std::string& name, bool json) {
  (void)json;  // JSON is YAML flow style: yaml-cpp reads both
  const YAML::Node root = ParseUntrustedYaml(text, name);
  if (!root.IsMap()) throw InputError(name, "the top level must be a map with a \"classes\" list");
  try {
    return ReadClassConfig(root, name);
  } catch (const YAML::Exception& e) {  // not expected (nodes are checked before use), but the file's fault
    throw InputError(name, fmt::format("not a class configuration ({})", e.msg));
  }
}

namespace {

// A key that is present with a value (OpenCV's FileStorage read `key:` with no value as absent).
bool Present(const YAML::Node& n) { return n.IsDefined() && !n.IsNull(); }

ClassConfig ReadClassConfig(const YAML::Node& root, const std::string& name) {
  ClassConfig cfg;
  const YAML::Node list = root["classes"];
  if (!list.IsDefined() || !list.IsSequence()) throw InputError(name, "\"classes\" must be a list" + YamlLineSuffix(list));
  int i = 0;
  for (auto it = list.begin(); it != list.end(); ++it, ++i) {
    const YAML::Node n = *it;
    const std::string where = fmt::format("{}: classes[{}]{}", name, i, YamlLineSuffix(n));
    if (!n.IsMap()) throw InputError(where, "must be a mapping with name/id, label, mobility");
    InterestClass c;
    const eval::CocoCategory* coco = nullptr;
    if (Present(n["id"])) {
      const std::optional<std::int64_t> id = YamlIsPlainNumber(n["id"]) ? YamlInteger(n["id"]) : std::nullopt;
      if (!id) throw InputError(where, "id must be an integer");
      for (const auto& k : eval::Coco80Categories())
        if (k.id == *id) coco = &k;
      if (!coco) throw InputError(where, fmt::format("{} is not a COCO category id", *id));
    } else if (Present(n["name"])) {
      if (!YamlIsString(n["name"])) throw InputError(where, "name must be a string");
      const std::string cname = n["name"].Scalar();
      coco = FindCocoCategory(cname);
      if (!coco) throw InputError(where, fmt::format("\"{}\" is not a COCO class name", cname));
    } else {
      throw InputError(where, "needs a name or an id");
    }
    c.category_id = coco->id;
    c.name = coco->name;
    c.label = YamlIsString(n["label"]) ? n["label"].Scalar() : c.name;
    if (!Present(n["mobility"])) throw InputError(where, "has no mobility");
    if (!YamlIsString(n["mobility"])) throw InputError(where, "mobility must be a string");
    c.mobility = ParseMobility(n["mobility"].Scalar(), where);
    cfg.classes.push_back(c);
  }
  const YAML::Node periods = root["update_period_s"];
  if (Present(periods)) {
    if (!periods.IsMap()) throw InputError(name, "update_period_s must be a mapping" + YamlLineSuffix(periods));
    auto read = [&](const char* key, double& v) {
      const YAML::Node p = periods[key];
      if (!Present(p)) return;
      if (!YamlIsPlainNumber(p)) {
        throw InputError(name, fmt::format("update_period_s.{} must be a number{}", key, YamlLineSuffix(p)));
      }
      v = *YamlNumber(p);
    };
    read("movable", cfg.movable_period_s);
    read("partially_movable", cfg.partially_movable_period_s);
    read("immovable", cfg.immovable_period_s);
  }
  const YAML::Node thresholds = root["score_thresholds"];
  if (Present(thresholds)) {
    if (!thresholds.IsMap()) throw InputError(name, "score_thresholds must be a mapping model -> {class: threshold}" + YamlLineSuffix(thresholds));
    for (auto it = thresholds.begin(); it != thresholds.end(); ++it) {
      if (!YamlIsString(it->first)) throw InputError(name, "score_thresholds: model names must be strings" + YamlLineSuffix(it->first));
      const std::string model = it->first.Scalar();
      const std::string where = fmt::format("{}: score_thresholds.{}{}", name, model, YamlLineSuffix(it->second));
      if (!it->second.IsMap()) throw InputError(where, "must be a mapping class -> threshold");
      ModelThresholds t;
      for (auto c = it->second.begin(); c != it->second.end(); ++c) {
        if (!YamlIsString(c->first)) throw InputError(where, "class names must be strings");
        const std::string key = c->first.Scalar();
        const std::optional<double> v = YamlIsPlainNumber(c->second) ? YamlNumber(c->second) : std::nullopt;
        if (!v || !(*v >= 0 && *v <= 1)) throw InputError(where, fmt::format("{} must be a number in [0, 1]", key));
        if (key == "default") {
          t.default_threshold = static_cast<float>(*v);
          continue;
        }
        const eval::CocoCategory* coco = FindCocoCategory(key);
        if (!coco) throw InputError(where, fmt::format("\"{}\" is not a COCO class name", key));
        t.per_class[coco->id] = static_cast<float>(*v);
      }
      cfg.score_thresholds[model] = t;
    }
  }
  try {
    cfg.Check();
  } catch (const OptionsError& e) {
    throw InputError(name, e.what());
  }
  return cfg;
}

std::string CocoName(int id) {
  for (const auto& k : eval::Coco80Categories())
    if (k.id == id) return k.name;
  return std::to_string(id);
}

// One model's thresholds as a flow mapping, valid in JSON and YAML alike: {"default": 0.260, "person": 0.350}.
std::string ThresholdsFlow(const ModelThresholds& t) {
  std::string s;
  if (t.default_threshold >= 0) s += fmt::format("\"default\": {:.3f}", t.default_threshold);
  for (const auto& [id, v] : t.per_class) s += fmt::format("{}\"{}\": {:.3f}", s.empty() ? "" : ", ", CocoName(id), v);
  return "{" + s + "}";
}

}  // namespace

void SaveClassConfig(const std::filesystem::path& path, const ClassConfig& cfg) {
  const bool json = path.extension() == ".json";
  std::string s;
  if (json) {
    s = "{\n  \"classes\": [\n";
    for (size_t i = 0; i < cfg.classes.size(); ++i) {
      const auto& c = cfg.classes[i];
      s += fmt::format("    {{\"id\": {}, \"name\": \"{}\", \"label\": \"{}\", \"mobility\": \"{}\"}}{}\n", c.category_id,
                       c.name, c.label, MobilityName(c.mobility), i + 1 < cfg.classes.size() ? "," : "");
    }
    s += fmt::format("  ],\n  \"update_period_s\": {{\"movable\": {}, \"partially_movable\": {}, \"immovable\": {}}}",
                     cfg.movable_period_s, cfg.partially_movable_period_s, cfg.immovable_period_s);
    if (!cfg.score_thresholds.empty()) {
      s += ",\n  \"score_thresholds\": {";
      const char* sep = "\n";
      for (const auto& [model, t] : cfg.score_thresholds) {
        s += fmt::format("{}    \"{}\": {}", sep, model, ThresholdsFlow(t));
        sep = ",\n";
      }
      s += "\n  }";
    }
    s += "\n}\n";
  } else {
    s = "# Vitrine classes of interest (COCO names or ids) and how often the twin refreshes them.\n"
        "# movable: every frame; partially_movable: every 5 minutes; immovable: every 24 hours.\n";
    if (!cfg.score_thresholds.empty())
      s += "# score_thresholds: per model (its description's name), fitted by `vitrine eval detect --fit-thresholds`.\n";
    s += "classes:\n";
    for (const auto& c : cfg.classes)
      s += fmt::format("  - {{ id: {}, name: \"{}\", label: \"{}\", mobility: {} }}\n", c.category_id, c.name, c.label,
                       MobilityName(c.mobility));
    s += fmt::format("update_period_s: {{ movable: {}, partially_movable: {}, immovable: {} }}\n", cfg.movable_period_s,
                     cfg.partially_movable_period_s, cfg.immovable_period_s);
    if (!cfg.score_thresholds.empty()) {
      s += "score_thresholds:\n";
      for (const auto& [model, t] : cfg.score_thresholds) s += fmt::format("  \"{}\": {}\n", model, ThresholdsFlow(t));
    }
  }
  WriteFileAtomically(path, s);
}

}  // namespace vitrine::detect
