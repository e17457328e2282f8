#pragma once
// Annotation format converters around the COCO data model:
// CVAT XML ("CVAT for images 1.1", boxes) <-> YOLO txt (one file per image) <-> COCO JSON,
// and COCO filtering to chosen classes. Malformed files throw InputError naming
// the file (and line / element) and the problem.
#include <filesystem>
#include <string>
#include <vector>

#include "vitrine/eval/detection_coco.h"

namespace vitrine::detect {

enum class DatasetFormat { kCoco, kYolo, kCvat };
DatasetFormat ParseDatasetFormat(const std::string& name);  // coco | yolo | cvat
// From the path: *.json -> COCO, *.xml -> CVAT, a directory -> YOLO.
DatasetFormat GuessDatasetFormat(const std::filesystem::path& path);

// CVAT for images 1.1. Image ids are CVAT's image ids; label names that are all
// COCO class names get COCO category ids, other label sets 1..n in label order.
// Shapes other than boxes (polygons, points ...) are skipped with a warning.
eval::CocoDataset ReadCvatXml(const std::filesystem::path& path);
// The same, from the file's text (`name` is used in error messages).
eval::CocoDataset ParseCvatXml(const std::string& text, const std::string& name);
void WriteCvatXml(const std::filesystem::path& path, const eval::CocoDataset& dataset);

// YOLO: `labels_dir/<image stem>.txt`, lines "class cx cy w h" normalised to the
// image; class names one a line in `names` (default labels_dir/classes.txt, or
// obj.names). Image sizes and file names come from the images in `images_dir`
// (default: labels_dir). Image ids: a numeric stem, else the 1-based index in name order.
eval::CocoDataset ReadYoloDataset(const std::filesystem::path& labels_dir, const std::filesystem::path& images_dir = {},
                                  const std::filesystem::path& names = {});
// Writes one .txt per image (empty when it has no boxes) and classes.txt (the
// categories in id order). Crowd annotations are skipped (YOLO has no crowd flag).
// A class names file (one name a line, blank lines skipped); throws InputError naming `name` when empty.
std::vector<std::string> ParseYoloClassNames(const std::string& text, const std::string& name);
// One label file's boxes ("class cx cy w h [score]" lines, `name` in messages) for `image` (id and
// size); class k gets category_ids[k] (`names_file` names the class list in messages). Ids are 0.
std::vector<eval::CocoAnnotation> ParseYoloLabels(const std::string& text, const std::string& name,
                                                  const eval::CocoImage& image, const std::vector<int>& category_ids,
                                                  const std::string& names_file);
void WriteYoloDataset(const std::filesystem::path& labels_dir, const eval::CocoDataset& dataset);

// Reads/writes any format (by `format`); `images_dir` is used by YOLO input.
eval::CocoDataset ReadDataset(const std::filesystem::path& path, DatasetFormat format,
                              const std::filesystem::path& images_dir = {});
void WriteDataset(const std::filesystem::path& path, DatasetFormat format, const eval::CocoDataset& dataset);

struct FilterOptions {
  std::vector<int> category_ids;  // keep these (COCO ids)
  bool drop_empty_images = false; // drop images left without annotations
  bool remap_ids = false;         // renumber kept categories 1..n (for training sets)
};
eval::CocoDataset FilterDataset(const eval::CocoDataset& dataset, const FilterOptions& options);

// Resolves a class list "interest" (the 9 office classes), "all" (empty = every
// class) or comma-separated COCO names/ids, against `dataset` categories (or COCO-80 when null).
std::vector<int> ParseClassList(const std::string& spec, const eval::CocoDataset* dataset = nullptr);

}  // namespace vitrine::detect
