#pragma once
// Operating points for a detector, chosen on data: precision / recall / F1 over
// score thresholds, per-class thresholds fitted to maximise the F1 over all
// evaluated classes, and k-fold cross-validation over images so that a threshold
// is always scored on images it was not chosen on.
//
// Matching follows EvaluateDetections' thresholded figures (per image and class,
// detections by descending score take the unmatched non-crowd GT of highest IoU >=
// match_iou): that greedy matching of the detections above a threshold is the prefix
// of the matching of all of them, so every threshold is counted from one matching.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "vitrine/eval/detection_coco.h"

namespace vitrine::eval {

struct MatchedDetection {
  int64_t image_id = 0;
  int class_index = 0;  // into MatchTable::category_ids
  float score = 0;
  bool true_positive = false;
};

struct MatchTable {
  std::vector<int> category_ids;
  std::vector<std::string> names;
  std::vector<int64_t> image_ids;
  std::vector<MatchedDetection> detections;       // every detection of an evaluated class
  std::map<int64_t, std::vector<int>> gt_counts;  // image -> non-crowd GT per class
};

// `category_ids` empty = every category of the ground truth. Throws InputError (naming
// `detections_name`) for a detection of an image that is not in the ground truth.
MatchTable MatchDetections(const CocoDataset& gt, const std::vector<CocoAnnotation>& detections,
                           const std::vector<int>& category_ids, double match_iou = 0.5,
                           const std::string& detections_name = "detections");

struct OperatingCounts {
  int tp = 0, fp = 0, fn = 0;
  double precision() const { return tp + fp > 0 ? static_cast<double>(tp) / (tp + fp) : 0.0; }
  double recall() const { return tp + fn > 0 ? static_cast<double>(tp) / (tp + fn) : 0.0; }
  double f1() const { return 2 * tp + fp + fn > 0 ? 2.0 * tp / (2.0 * tp + fp + fn) : 0.0; }
  OperatingCounts& operator+=(const OperatingCounts& o) {
    tp += o.tp, fp += o.fp, fn += o.fn;
    return *this;
  }
};

// Per-class counts on the images of `images` (empty = all) with one threshold per
// class (`thresholds.size()` = number of classes).
std::vector<OperatingCounts> CountAt(const MatchTable& table, const std::vector<float>& thresholds,
                                     const std::vector<int64_t>& images = {});
OperatingCounts Total(const std::vector<OperatingCounts>& per_class);

struct SweepRow {
  float threshold = 0;
  OperatingCounts overall;
  std::vector<OperatingCounts> per_class;
};
// One row per threshold, the same threshold for every class.
std::vector<SweepRow> SweepThresholds(const MatchTable& table, const std::vector<float>& thresholds,
                                      const std::vector<int64_t>& images = {});

struct FitOptions {
  std::vector<float> grid;  // candidate thresholds; empty = 0.05, 0.06, ..., 0.95
  bool per_class = true;    // false: one threshold for all classes
  // Classes with fewer GT than this on the fitting images keep the global threshold
  // (a per-class fit on two or three instances only learns noise).
  int min_support = 8;
  int passes = 3;  // coordinate-ascent passes over the classes
};
// Thresholds (one per class) maximising the overall F1 on `images`: the best global
// threshold, then (per_class) coordinate ascent class by class.
std::vector<float> FitThresholds(const MatchTable& table, const FitOptions& options, const std::vector<int64_t>& images = {});

struct CrossValidation {
  int folds = 0;
  OperatingCounts pooled;               // held-out counts summed over the folds
  std::vector<OperatingCounts> per_class;  // pooled per class
  std::vector<double> fold_f1;
  std::vector<std::vector<float>> fold_thresholds;
};
// k-fold over images (assigned by a seeded shuffle): fit on k - 1 folds, count on the last.
CrossValidation CrossValidateThresholds(const MatchTable& table, const FitOptions& options, int folds, uint32_t seed = 1);

// Markdown tables: the sweep (overall P/R/F1 per threshold, and each class's best F1),
// fitted thresholds, cross-validated figures.
std::string FormatSweep(const MatchTable& table, const std::vector<SweepRow>& rows);
std::string FormatThresholds(const MatchTable& table, const std::vector<float>& thresholds, const OperatingCounts& on_fit);
std::string FormatCrossValidation(const MatchTable& table, const CrossValidation& global, const CrossValidation& per_class);

}  // namespace vitrine::eval
