#pragma once
// COCO instances / results data model (the subset Vitrine reads and writes) with
// JSON I/O that names the file and the problem on malformed input.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vitrine::eval {

struct CocoImage {
  int64_t id = 0;
  std::string file_name;
  int width = 0;
  int height = 0;
};

struct CocoCategory {
  int id = 0;
  std::string name;
  std::string supercategory;
};

// One ground-truth annotation or one detection (results format: score set, id
// assigned on load). bbox is [x, y, w, h] in pixels.
struct CocoAnnotation {
  int64_t id = 0;
  int64_t image_id = 0;
  int category_id = 0;
  std::array<double, 4> bbox{0, 0, 0, 0};
  double area = 0;        // ground truth: the file's `area` (segment area); results: w * h
  bool iscrowd = false;
  bool ignore = false;    // optional `ignore` flag of some GT files (pycocotools overrides it by iscrowd)
  double score = 1.0;     // detections only
  std::string segmentation_json;  // raw JSON text, kept so that filters and converters pass it through
};

struct CocoDataset {
  std::vector<CocoImage> images;
  std::vector<CocoAnnotation> annotations;
  std::vector<CocoCategory> categories;
  std::string info_json;      // raw JSON text of `info` (empty when absent)
  std::string licenses_json;  // raw JSON text of `licenses`

  const CocoCategory* FindCategory(int id) const;
  const CocoCategory* FindCategory(const std::string& name) const;
  const CocoImage* FindImage(int64_t id) const;
};

// Reads an instances file (images, annotations, categories: all three lists are
// required, an empty list is fine). Throws InputError naming `path` for unreadable
// files, bad JSON, missing fields, wrong types, out-of-range numbers (negative image
// sizes), duplicate ids or annotations that reference unknown images or categories.
CocoDataset ReadCocoDataset(const std::filesystem::path& path);
CocoDataset ParseCocoDataset(const std::string& json_text, const std::string& name);
void WriteCocoDataset(const std::filesystem::path& path, const CocoDataset& dataset);
std::string CocoDatasetToJson(const CocoDataset& dataset);

// Reads a results file (a JSON list of {image_id, category_id, bbox, score}).
// Like pycocotools' loadRes, ids are 1..n in file order and area = w * h.
std::vector<CocoAnnotation> ReadCocoResults(const std::filesystem::path& path);
std::vector<CocoAnnotation> ParseCocoResults(const std::string& json_text, const std::string& name);
void WriteCocoResults(const std::filesystem::path& path, const std::vector<CocoAnnotation>& detections);
std::string CocoResultsToJson(const std::vector<CocoAnnotation>& detections);

// The 80 COCO 2017 detection categories with their official ids (1..90 with gaps),
// in the usual model output order (index 0 = person ... 79 = toothbrush).
const std::vector<CocoCategory>& Coco80Categories();

}  // namespace vitrine::eval
