#pragma once
// Where the twin loop's boxes come from: a detection model, or the synthetic office's
// exact boxes. Both behind one small interface so the scheduler (box_scheduler.h) and
// its worker thread (detector_worker.h) treat them alike, and tests can count calls.
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/detect/classes.h"
#include "vitrine/twin/frame_source.h"

namespace vitrine::detect {
class Detector;
}

namespace vitrine::twin {

struct DetectedBox {
  cv::Rect2f box;
  std::string object_class;  // COCO name
  float score = 1;
  int truth_id = 0;  // synthetic source: the world item (truth boxes only)
};

class BoxDetector {
 public:
  virtual ~BoxDetector() = default;
  // Boxes of the classes of interest in `frame`. Called from one thread at a time.
  virtual std::vector<DetectedBox> Detect(const Frame& frame) = 0;
};

// A detection model; keeps the classes of `classes` with score >= `min_score`.
class ModelBoxDetector final : public BoxDetector {
 public:
  ModelBoxDetector(std::unique_ptr<detect::Detector> detector, detect::ClassConfig classes, float min_score);
  // Borrows `detector`, which must outlive this object.
  ModelBoxDetector(detect::Detector& detector, detect::ClassConfig classes, float min_score);
  ~ModelBoxDetector() override;
  std::vector<DetectedBox> Detect(const Frame& frame) override;

 private:
  std::unique_ptr<detect::Detector> owned_;
  detect::Detector* detector_;
  detect::ClassConfig classes_;
  float min_score_;
};

// The synthetic office's exact boxes (Frame::truth); throws InputError for a frame without them.
class TruthBoxDetector final : public BoxDetector {
 public:
  explicit TruthBoxDetector(detect::ClassConfig classes);
  std::vector<DetectedBox> Detect(const Frame& frame) override;

 private:
  detect::ClassConfig classes_;
};

}  // namespace vitrine::twin
