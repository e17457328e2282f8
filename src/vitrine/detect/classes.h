#pragma once
// Classes of interest for the office/gallery twin and their mobility (how often
// the twin refreshes them). Configurable from YAML or JSON:
//
//   classes:                         # JSON: {"classes": [{...}], "update_period_s": {...}}
//     - { name: "dining table", label: desk, mobility: immovable }
//     - { name: person, mobility: movable }
//   update_period_s: { movable: 0, partially_movable: 300, immovable: 86400 }
//
// `name` is a COCO class name (Darknet spellings such as "diningtable" accepted)
// or `id` a COCO category id; `label` is the name shown to users (default: name).
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "vitrine/eval/detection_coco.h"

namespace vitrine::detect {

enum class Mobility { kMovable, kPartiallyMovable, kImmovable };
const char* MobilityName(Mobility m);  // movable | partially_movable | immovable
Mobility ParseMobility(const std::string& name, const std::string& where);  // throws InputError naming `where`

struct InterestClass {
  int category_id = 0;
  std::string name;   // COCO name
  std::string label;  // user-facing name ("desk", "monitor")
  Mobility mobility = Mobility::kMovable;
};

// Score thresholds fitted on data for one model (`vitrine eval detect --fit-thresholds`):
//   score_thresholds:
//     picodet-s-416: { default: 0.35, person: 0.41, "dining table": 0.30 }
struct ModelThresholds {
  float default_threshold = -1;     // -1: the model's own
  std::map<int, float> per_class;  // COCO category id -> threshold
  bool operator==(const ModelThresholds&) const = default;
};

struct ClassConfig {
  std::vector<InterestClass> classes;
  std::map<std::string, ModelThresholds> score_thresholds;  // by model name (model description "name")
  double movable_period_s = 0;         // 0 = every frame
  double partially_movable_period_s = 300;
  double immovable_period_s = 86400;

  const InterestClass* Find(int category_id) const;
  double UpdatePeriod(Mobility m) const;
  std::vector<int> CategoryIds() const;
  // Indices into a model's class list of the classes of interest.
  std::vector<int> ClassIndices(const std::vector<eval::CocoCategory>& model_classes) const;
  void Check() const;
};

// person, chair (movable); keyboard, laptop, tv "monitor", mouse (partially movable);
// dining table "desk", refrigerator, couch (immovable).
ClassConfig DefaultClassConfig();
// data/detect/office_classes.yaml of the source tree (the defaults plus fitted score thresholds).
std::filesystem::path ShippedClassConfigPath();
// `path` when given, else the shipped file when present, else DefaultClassConfig().
ClassConfig LoadClassConfigOrDefault(const std::filesystem::path& path);
// .yaml/.yml/.json; throws InputError naming the file and the problem.
ClassConfig LoadClassConfig(const std::filesystem::path& path);
// The same, from the file's text: JSON when `json`, else YAML (`name` is used in error messages). Both
// are read by yaml-cpp (JSON is YAML flow style), never by OpenCV's FileStorage.
ClassConfig ParseClassConfig(std::string text, const std::string& name, bool json);
void SaveClassConfig(const std::filesystem::path& path, const ClassConfig& config);

// COCO category by name (official or Darknet spelling); nullptr when unknown.
const eval::CocoCategory* FindCocoCategory(const std::string& name);

}  // namespace vitrine::detect
