#include "vitrine/eval/detection_coco.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <set>
#include <unordered_set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::eval {

using nlohmann::json;

namespace {

constexpr int64_t kMaxCocoImageSide = 1 << 20;

json ParseJson(const std::string& text, const std::string& name) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for numbers like 1e309
    throw InputError(name, fmt::format("not valid JSON ({})", e.what()));
  }
}

// Field access with errors that say where: "annotations[3].bbox: ...".
const json& Field(const json& obj, const char* key, const std::string& name, const std::string& where) {
  if (!obj.is_object()) throw InputError(name, fmt::format("{} is not an object", where));
  auto it = obj.find(key);
  if (it == obj.end()) throw InputError(name, fmt::format("{} has no \"{}\"", where, key));
  return *it;
}

int64_t GetInt(const json& obj, const char* key, const std::string& name, const std::string& where) {
  const json& v = Field(obj, key, name, where);
  if (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX))
    throw InputError(name, fmt::format("{}.{} is out of range, got {}", where, key, v.dump()));
  if (v.is_number_integer()) return v.get<int64_t>();
  if (v.is_number_float()) {
    double d = v.get<double>();
    if (std::floor(d) == d && std::abs(d) < 9e15) return static_cast<int64_t>(d);
  }
  throw InputError(name, fmt::format("{}.{} must be an integer, got {}", where, key, v.dump()));
}

// An integer that must fit an int and lie in [lo, hi].
int GetIntIn(const json& obj, const char* key, int64_t lo, int64_t hi, const std::string& name, const std::string& where) {
  const int64_t v = GetInt(obj, key, name, where);
  if (v < lo || v > hi) throw InputError(name, fmt::format("{}.{} must be in [{}, {}], got {}", where, key, lo, hi, v));
  return static_cast<int>(v);
}

double GetNumber(const json& v, const std::string& name, const std::string& where) {
  if (!v.is_number()) throw InputError(name, fmt::format("{} must be a number, got {}", where, v.dump()));
  double d = v.get<double>();
  if (!std::isfinite(d)) throw InputError(name, fmt::format("{} is not finite", where));
  return d;
}

std::array<double, 4> GetBox(const json& obj, const std::string& name, const std::string& where) {
  const json& b = Field(obj, "bbox", name, where);
  if (!b.is_array() || b.size() != 4)
    throw InputError(name, fmt::format("{}.bbox must be [x, y, w, h], got {}", where, b.dump()));
  std::array<double, 4> box{};
  for (int i = 0; i < 4; ++i) box[i] = GetNumber(b[i], name, fmt::format("{}.bbox[{}]", where, i));
  if (box[2] < 0 || box[3] < 0)
    throw InputError(name, fmt::format("{}.bbox has a negative width or height: {}", where, b.dump()));
  return box;
}

const json& GetArray(const json& root, const char* key, const std::string& name) {
  const json& v = Field(root, key, name, "the top-level object");
  if (!v.is_array()) throw InputError(name, fmt::format("\"{}\" must be a list", key));
  return v;
}

}  // namespace

const CocoCategory* CocoDataset::FindCategory(int id) const {
  for (const auto& c : categories)
    if (c.id == id) return &c;
  return nullptr;
}

const CocoCategory* CocoDataset::FindCategory(const std::string& name) const {
  for (const auto& c : categories)
    if (c.name == name) return &c;
  return nullptr;
}

const CocoImage* CocoDataset::FindImage(int64_t id) const {
  for (const auto& im : images)
    if (im.id == id) return &im;
  return nullptr;
}

namespace {

CocoDataset ParseCocoDatasetJson(const std::string& text, const std::string& name) {
  json root = ParseJson(text, name);
  if (!root.is_object()) throw InputError(name, "a COCO instances file must be a JSON object (is this a results list?)");
  CocoDataset ds;
  std::unordered_set<int64_t> image_ids;
  const json& images = GetArray(root, "images", name);
  for (size_t i = 0; i < images.size(); ++i) {
    std::string where = fmt::format("images[{}]", i);
    CocoImage im;
    im.id = GetInt(images[i], "id", name, where);
    if (images[i].contains("file_name") && images[i]["file_name"].is_string())
      im.file_name = images[i]["file_name"].get<std::string>();
    // 0 = unknown (some converters write it); a size is positive.
    if (images[i].contains("width")) im.width = GetIntIn(images[i], "width", 0, kMaxCocoImageSide, name, where);
    if (images[i].contains("height")) im.height = GetIntIn(images[i], "height", 0, kMaxCocoImageSide, name, where);
    if (!image_ids.insert(im.id).second) throw InputError(name, fmt::format("{}: duplicate image id {}", where, im.id));
    ds.images.push_back(std::move(im));
  }
  std::set<int> category_ids;
  {
    const json& cats = GetArray(root, "categories", name);
    for (size_t i = 0; i < cats.size(); ++i) {
      std::string where = fmt::format("categories[{}]", i);
      CocoCategory c;
      c.id = GetIntIn(cats[i], "id", INT32_MIN, INT32_MAX, name, where);
      const json& n = Field(cats[i], "name", name, where);
      if (!n.is_string()) throw InputError(name, where + ".name must be a string");
      c.name = n.get<std::string>();
      if (cats[i].contains("supercategory") && cats[i]["supercategory"].is_string())
        c.supercategory = cats[i]["supercategory"].get<std::string>();
      if (!category_ids.insert(c.id).second) throw InputError(name, fmt::format("{}: duplicate category id {}", where, c.id));
      ds.categories.push_back(std::move(c));
    }
  }
  std::unordered_set<int64_t> ann_ids;
  {
    const json& anns = GetArray(root, "annotations", name);
    for (size_t i = 0; i < anns.size(); ++i) {
      std::string where = fmt::format("annotations[{}]", i);
      const json& a = anns[i];
      CocoAnnotation ann;
      ann.id = GetInt(a, "id", name, where);
      ann.image_id = GetInt(a, "image_id", name, where);
      ann.category_id = GetIntIn(a, "category_id", INT32_MIN, INT32_MAX, name, where);
      ann.bbox = GetBox(a, name, where);
      ann.area = a.contains("area") ? GetNumber(a["area"], name, where + ".area") : ann.bbox[2] * ann.bbox[3];
      if (a.contains("iscrowd")) ann.iscrowd = GetInt(a, "iscrowd", name, where) != 0;
      if (a.contains("ignore")) ann.ignore = GetInt(a, "ignore", name, where) != 0;
      if (a.contains("score")) ann.score = GetNumber(a["score"], name, where + ".score");
      if (a.contains("segmentation")) ann.segmentation_json = a["segmentation"].dump();
      if (ann.id <= 0) throw InputError(name, fmt::format("{}: annotation id must be > 0, got {}", where, ann.id));
      if (!ann_ids.insert(ann.id).second) throw InputError(name, fmt::format("{}: duplicate annotation id {}", where, ann.id));
      if (!image_ids.count(ann.image_id))
        throw InputError(name, fmt::format("{}: image_id {} is not in \"images\"", where, ann.image_id));
      if (!category_ids.count(ann.category_id))
        throw InputError(name, fmt::format("{}: category_id {} is not in \"categories\"", where, ann.category_id));
      ds.annotations.push_back(std::move(ann));
    }
  }
  if (root.contains("info")) ds.info_json = root["info"].dump();
  if (root.contains("licenses")) ds.licenses_json = root["licenses"].dump();
  return ds;
}

}  // namespace

CocoDataset ParseCocoDataset(const std::string& text, const std::string& name) {
  try {
    return ParseCocoDatasetJson(text, name);
  } catch (const json::exception& e) {  // a type or range error the field checks did not foresee
    throw InputError(name, fmt::format("malformed COCO instances file ({})", e.what()));
  }
}

CocoDataset ReadCocoDataset(const std::filesystem::path& path) { return ParseCocoDataset(ReadFile(path), path.string()); }

std::string CocoDatasetToJson(const CocoDataset& ds) {
  json root = json::object();
  if (!ds.info_json.empty()) root["info"] = json::parse(ds.info_json);
  if (!ds.licenses_json.empty()) root["licenses"] = json::parse(ds.licenses_json);
  json images = json::array();
  for (const auto& im : ds.images)
    images.push_back({{"id", im.id}, {"file_name", im.file_name}, {"width", im.width}, {"height", im.height}});
  json anns = json::array();
  for (const auto& a : ds.annotations) {
    json j = {{"id", a.id},
              {"image_id", a.image_id},
              {"category_id", a.category_id},
              {"bbox", {a.bbox[0], a.bbox[1], a.bbox[2], a.bbox[3]}},
              {"area", a.area},
              {"iscrowd", a.iscrowd ? 1 : 0}};
    if (!a.segmentation_json.empty()) j["segmentation"] = json::parse(a.segmentation_json);
    if (a.ignore) j["ignore"] = 1;
    anns.push_back(std::move(j));
  }
  json cats = json::array();
  for (const auto& c : ds.categories) cats.push_back({{"id", c.id}, {"name", c.name}, {"supercategory", c.supercategory}});
  root["images"] = std::move(images);
  root["annotations"] = std::move(anns);
  root["categories"] = std::move(cats);
  return root.dump();
}

void WriteCocoDataset(const std::filesystem::path& path, const CocoDataset& ds) {
  WriteFileAtomically(path, CocoDatasetToJson(ds));
}

namespace {

std::vector<CocoAnnotation> ParseCocoResultsJson(const std::string& text, const std::string& name) {
  json root = ParseJson(text, name);
  if (!root.is_array()) throw InputError(name, "a COCO results file must be a JSON list of detections");
  std::vector<CocoAnnotation> dets;
  dets.reserve(root.size());
  for (size_t i = 0; i < root.size(); ++i) {
    std::string where = fmt::format("[{}]", i);
    const json& r = root[i];
    CocoAnnotation d;
    d.id = static_cast<int64_t>(i) + 1;
    d.image_id = GetInt(r, "image_id", name, where);
    d.category_id = GetIntIn(r, "category_id", INT32_MIN, INT32_MAX, name, where);
    d.bbox = GetBox(r, name, where);
    d.score = GetNumber(Field(r, "score", name, where), name, where + ".score");
    d.area = d.bbox[2] * d.bbox[3];
    dets.push_back(d);
  }
  return dets;
}

}  // namespace

std::vector<CocoAnnotation> ParseCocoResults(const std::string& text, const std::string& name) {
  try {
    return ParseCocoResultsJson(text, name);
  } catch (const json::exception& e) {
    throw InputError(name, fmt::format("malformed COCO results file ({})", e.what()));
  }
}

std::vector<CocoAnnotation> ReadCocoResults(const std::filesystem::path& path) {
  return ParseCocoResults(ReadFile(path), path.string());
}

std::string CocoResultsToJson(const std::vector<CocoAnnotation>& dets) {
  json root = json::array();
  for (const auto& d : dets)
    root.push_back({{"image_id", d.image_id},
                    {"category_id", d.category_id},
                    {"bbox", {d.bbox[0], d.bbox[1], d.bbox[2], d.bbox[3]}},
                    {"score", d.score}});
  return root.dump();
}

void WriteCocoResults(const std::filesystem::path& path, const std::vector<CocoAnnotation>& dets) {
  WriteFileAtomically(path, CocoResultsToJson(dets));
}

const std::vector<CocoCategory>& Coco80Categories() {
  static const std::vector<CocoCategory> kCategories = {
      {1, "person", "person"}, {2, "bicycle", "vehicle"}, {3, "car", "vehicle"}, {4, "motorcycle", "vehicle"},
      {5, "airplane", "vehicle"}, {6, "bus", "vehicle"}, {7, "train", "vehicle"}, {8, "truck", "vehicle"},
      {9, "boat", "vehicle"}, {10, "traffic light", "outdoor"}, {11, "fire hydrant", "outdoor"},
      {13, "stop sign", "outdoor"}, {14, "parking meter", "outdoor"}, {15, "bench", "outdoor"},
      {16, "bird", "animal"}, {17, "cat", "animal"}, {18, "dog", "animal"}, {19, "horse", "animal"},
      {20, "sheep", "animal"}, {21, "cow", "animal"}, {22, "elephant", "animal"}, {23, "bear", "animal"},
      {24, "zebra", "animal"}, {25, "giraffe", "animal"}, {27, "backpack", "accessory"},
      {28, "umbrella", "accessory"}, {31, "handbag", "accessory"}, {32, "tie", "accessory"},
      {33, "suitcase", "accessory"}, {34, "frisbee", "sports"}, {35, "skis", "sports"},
      {36, "snowboard", "sports"}, {37, "sports ball", "sports"}, {38, "kite", "sports"},
      {39, "baseball bat", "sports"}, {40, "baseball glove", "sports"}, {41, "skateboard", "sports"},
      {42, "surfboard", "sports"}, {43, "tennis racket", "sports"}, {44, "bottle", "kitchen"},
      {46, "wine glass", "kitchen"}, {47, "cup", "kitchen"}, {48, "fork", "kitchen"}, {49, "knife", "kitchen"},
      {50, "spoon", "kitchen"}, {51, "bowl", "kitchen"}, {52, "banana", "food"}, {53, "apple", "food"},
      {54, "sandwich", "food"}, {55, "orange", "food"}, {56, "broccoli", "food"}, {57, "carrot", "food"},
      {58, "hot dog", "food"}, {59, "pizza", "food"}, {60, "donut", "food"}, {61, "cake", "food"},
      {62, "chair", "furniture"}, {63, "couch", "furniture"}, {64, "potted plant", "furniture"},
      {65, "bed", "furniture"}, {67, "dining table", "furniture"}, {70, "toilet", "furniture"},
      {72, "tv", "electronic"}, {73, "laptop", "electronic"}, {74, "mouse", "electronic"},
      {75, "remote", "electronic"}, {76, "keyboard", "electronic"}, {77, "cell phone", "electronic"},
      {78, "microwave", "appliance"}, {79, "oven", "appliance"}, {80, "toaster", "appliance"},
      {81, "sink", "appliance"}, {82, "refrigerator", "appliance"}, {84, "book", "indoor"},
      {85, "clock", "indoor"}, {86, "vase", "indoor"}, {87, "scissors", "indoor"}, {88, "teddy bear", "indoor"},
      {89, "hair drier", "indoor"}, {90, "toothbrush", "indoor"}};
  return kCategories;
}

}  // namespace vitrine::eval
