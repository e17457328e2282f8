#include "vitrine/twin/box_detector.h"

#include "vitrine/core/error.h"
#include "vitrine/detect/detector.h"

namespace vitrine::twin {

ModelBoxDetector::ModelBoxDetector(std::unique_ptr<detect::Detector> detector, detect::ClassConfig classes, float min_score)
    : owned_(std::move(detector)), detector_(owned_.get()), classes_(std::move(classes)), min_score_(min_score) {
  if (!detector_) throw std::invalid_argument("ModelBoxDetector: no detector");
}

ModelBoxDetector::ModelBoxDetector(detect::Detector& detector, detect::ClassConfig classes, float min_score)
    : detector_(&detector), classes_(std::move(classes)), min_score_(min_score) {}

ModelBoxDetector::~ModelBoxDetector() = default;

std::vector<DetectedBox> ModelBoxDetector::Detect(const Frame& frame) {
  std::vector<DetectedBox> out;
  for (const auto& d : detector_->Detect(frame.image)) {
    const detect::InterestClass* ic = classes_.Find(d.category_id);
    if (ic && d.score >= min_score_) out.push_back({d.box, ic->name, d.score, 0});
  }
  return out;
}

TruthBoxDetector::TruthBoxDetector(detect::ClassConfig classes) : classes_(std::move(classes)) {}

std::vector<DetectedBox> TruthBoxDetector::Detect(const Frame& frame) {
  if (frame.truth.empty() && frame.world.empty())
    throw InputError(frame.name, "no detector and the frame carries no ground-truth boxes (only the synthetic source has them)");
  std::vector<DetectedBox> out;
  for (const auto& b : frame.truth) {
    const eval::CocoCategory* cat = detect::FindCocoCategory(b.object_class);
    if (cat && classes_.Find(cat->id)) out.push_back({b.box, cat->name, 1.0f, b.item_id});
  }
  return out;
}

}  // namespace vitrine::twin
