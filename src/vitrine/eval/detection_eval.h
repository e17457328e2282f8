#pragma once
// COCO-style bounding-box evaluation that follows pycocotools' COCOeval
// (iouType "bbox") rule for rule: area ranges on the annotation `area`,
// crowd regions (IoU = intersection / detection area, may match many
// detections, matched detections ignored), maxDets 1/10/100 per image and
// class, greedy matching by score, 101-point interpolated precision. On top of
// the 12 stats: per-class AP, precision/recall/F1 at a score threshold, mean IoU
// of the matches and a confusion matrix.
#include <array>
#include <string>
#include <vector>

#include "vitrine/eval/detection_coco.h"

namespace vitrine::eval {

struct DetectionEvalOptions {
  // Categories to evaluate (COCO ids); empty = every category of the ground truth.
  std::vector<int> category_ids;
  // Score threshold for the precision / recall / F1 / mean IoU / confusion figures.
  double score_threshold = 0.25;
  // IoU needed for a match in those thresholded figures.
  double match_iou = 0.5;
  std::array<int, 3> max_dets{1, 10, 100};
  // Names of the inputs for messages (usually their paths).
  std::string ground_truth_name = "ground truth";
  std::string detections_name = "detections";
  void Check() const;
};

// Names of pycocotools' 12 summary numbers, in its order.
const std::array<const char*, 12>& CocoStatNames();

struct DetectionCounts {
  int num_gt = 0;    // non-crowd ground truth
  int num_dets = 0;  // detections with score >= threshold
  int tp = 0, fp = 0, fn = 0;
  double precision = 0, recall = 0, f1 = 0;
  double mean_iou = 0;  // over true positives
};

struct DetectionClassResult {
  int category_id = 0;
  std::string name;
  double ap = -1;    // AP@[.5:.95], -1 when the class has no ground truth
  double ap50 = -1;
  double ap75 = -1;
  DetectionCounts counts;
};

struct DetectionEvalResult {
  // pycocotools' stats: AP, AP50, AP75, APs, APm, APl, AR1, AR10, AR100, ARs, ARm, ARl (-1 = undefined).
  std::array<double, 12> stats{};
  std::vector<DetectionClassResult> per_class;
  DetectionCounts overall;  // summed over the evaluated classes
  double score_threshold = 0;
  double match_iou = 0;
  // confusion[g][p]: g = ground-truth class index (last = background, i.e. a false
  // positive), p = predicted class index (last = background, i.e. a miss).
  // Row sums = ground-truth counts, column sums = detection counts.
  std::vector<std::string> confusion_labels;
  std::vector<std::vector<int>> confusion;
};

// Evaluates `detections` (results format, as ReadCocoResults gives) against
// `ground_truth`. Throws InputError when a detection names an image that is not
// in the ground truth (as pycocotools' loadRes does).
DetectionEvalResult EvaluateDetections(const CocoDataset& ground_truth, const std::vector<CocoAnnotation>& detections,
                                       const DetectionEvalOptions& options = {});

// pycocotools-style summary lines, per-class table, thresholded figures and confusion matrix.
std::string FormatDetectionReport(const DetectionEvalResult& result);
// The same as JSON (stats at full precision).
std::string DetectionReportToJson(const DetectionEvalResult& result);

// IoU of two [x, y, w, h] boxes as pycocotools computes it (crowd: over the detection's area).
double BoxIou(const std::array<double, 4>& det, const std::array<double, 4>& gt, bool crowd = false);

}  // namespace vitrine::eval
