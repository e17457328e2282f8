#include "vitrine/detect/classes.h"

#include <fmt/format.h>

#include <opencv2/core.hpp>
#include <set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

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
ClassConfig ReadClassConfig(const cv::FileStorage& fs, const std::string& name);
}  // namespace

ClassConfig ParseClassConfig(std::string text, const std::string& name, bool json) {
  cv::FileStorage fs;
  try {
    // FileStorage wants the YAML header; add it when the file has none.
    if (!json && text.rfind("%YAML", 0) != 0) text = "%YAML:1.0\n---\n" + text;
    fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY |
                      (json ? cv::FileStorage::FORMAT_JSON : cv::FileStorage::FORMAT_YAML));
  } catch (const cv::Exception& e) {
    throw InputError(name, fmt::format("cannot parse: {}", e.err));
  } catch (const std::exception& e) {  // OpenCV's YAML parser lets e.g. std::length_error through
    throw InputError(name, fmt::format("cannot parse: {}", e.what()));
  }
  if (!fs.isOpened()) throw InputError(name, "cannot parse");
  if (!fs.root().isMap()) throw InputError(name, "the top level must be a map with a \"classes\" list");
  try {
    return ReadClassConfig(fs, name);
  } catch (const cv::Exception& e) {  // e.g. a top level that is a list, not a map
    throw InputError(name, fmt::format("not a class configuration ({})", e.err));
  }
}

namespace {

ClassConfig ReadClassConfig(const cv::FileStorage& fs, const std::string& name) {
  ClassConfig cfg;
  cv::FileNode list = fs["classes"];
  if (!list.isSeq()) throw InputError(name, "\"classes\" must be a list");
  int i = 0;
  for (auto it = list.begin(); it != list.end(); ++it, ++i) {
    cv::FileNode n = *it;
    const std::string where = fmt::format("{}: classes[{}]", name, i);
    if (!n.isMap()) throw InputError(where, "must be a mapping with name/id, label, mobility");
    InterestClass c;
    const eval::CocoCategory* coco = nullptr;
    if (!n["id"].empty()) {
      if (!n["id"].isInt()) throw InputError(where, "id must be an integer");
      int id = static_cast<int>(n["id"]);
      for (const auto& k : eval::Coco80Categories())
        if (k.id == id) coco = &k;
      if (!coco) throw InputError(where, fmt::format("{} is not a COCO category id", id));
    } else if (!n["name"].empty()) {
      if (!n["name"].isString()) throw InputError(where, "name must be a string");
      std::string cname = static_cast<std::string>(n["name"]);
      coco = FindCocoCategory(cname);
      if (!coco) throw InputError(where, fmt::format("\"{}\" is not a COCO class name", cname));
    } else {
      throw InputError(where, "needs a name or an id");
    }
    c.category_id = coco->id;
    c.name = coco->name;
    c.label = n["label"].isString() ? static_cast<std::string>(n["label"]) : c.name;
    if (n["mobility"].empty()) throw InputError(where, "has no mobility");
    if (!n["mobility"].isString()) throw InputError(where, "mobility must be a string");
    c.mobility = ParseMobility(static_cast<std::string>(n["mobility"]), where);
    cfg.classes.push_back(c);
  }
  cv::FileNode periods = fs["update_period_s"];
  if (!periods.empty()) {
    if (!periods.isMap()) throw InputError(name, "update_period_s must be a mapping");
    auto read = [&](const char* key, double& v) {
      cv::FileNode p = periods[key];
      if (p.empty()) return;
      if (!p.isReal() && !p.isInt()) throw InputError(name, fmt::format("update_period_s.{} must be a number", key));
      v = static_cast<double>(p);
    };
    read("movable", cfg.movable_period_s);
    read("partially_movable", cfg.partially_movable_period_s);
    read("immovable", cfg.immovable_period_s);
  }
  try {
    cfg.Check();
  } catch (const OptionsError& e) {
    throw InputError(name, e.what());
  }
  return cfg;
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
    s += fmt::format(
        "  ],\n  \"update_period_s\": {{\"movable\": {}, \"partially_movable\": {}, \"immovable\": {}}}\n}}\n",
        cfg.movable_period_s, cfg.partially_movable_period_s, cfg.immovable_period_s);
  } else {
    s = "# Vitrine classes of interest and their mobility\nclasses:\n";
    for (const auto& c : cfg.classes)
      s += fmt::format("  - {{ id: {}, name: \"{}\", label: \"{}\", mobility: {} }}\n", c.category_id, c.name, c.label,
                       MobilityName(c.mobility));
    s += fmt::format("update_period_s: {{ movable: {}, partially_movable: {}, immovable: {} }}\n", cfg.movable_period_s,
                     cfg.partially_movable_period_s, cfg.immovable_period_s);
  }
  WriteFileAtomically(path, s);
}

}  // namespace vitrine::detect
