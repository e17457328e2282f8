#pragma once
// Weighted box fusion (Solovyev et al. 2021) of the detections of several views
// or models: per class, boxes by descending score join the fused box they overlap
// most (IoU >= iou_threshold, at most one box per source), the fused box is their
// score-weighted mean and its score the weighted mean of the sources' scores, a
// source that saw nothing contributing 0. Unlike NMS over the union, an object
// seen by one source only keeps a fraction of its score, which lifts precision.
#include <vector>

#include "vitrine/detect/yolo_decode.h"
#include "vitrine/eval/detection_coco.h"

namespace vitrine::detect {

struct FusionOptions {
  float iou_threshold = 0.55f;
  std::vector<float> weights;  // per source (empty = equal)
  float nms_threshold = 0.45f;  // class-wise NMS within each source first (0 = none)
  void Check() const;
};

// `per_source[s]` = candidates of source s (Candidate::batch_index is ignored).
// Returns fused candidates, batch_index = number of sources that contributed.
std::vector<Candidate> FuseBoxes(const std::vector<std::vector<Candidate>>& per_source, const FusionOptions& options);

// Fuses COCO result lists (one per model) image by image. `names` are used in
// messages. Throws OptionsError when the weights do not match the inputs.
std::vector<eval::CocoAnnotation> FuseResults(const std::vector<std::vector<eval::CocoAnnotation>>& results,
                                              const FusionOptions& options);

}  // namespace vitrine::detect
