#pragma once
// Object detector on OpenCV dnn: Darknet cfg/weights (Yolo-Fastest) and ONNX
// YOLO exports (v5/v7/v8, decoded by output shape). Plain resize or letterbox,
// confidence threshold, class-wise NMS, batches, optional test-time flip and tiling.
#include <filesystem>
#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/detect/yolo_decode.h"
#include "vitrine/eval/detection_coco.h"

namespace vitrine::detect {

// Largest network input side accepted (an input of 4096 x 4096 is already a 200 MB blob).
constexpr int kMaxInputSide = 4096;

// auto: stretch for darknet, letterbox for ONNX; top-left: letterbox with the image in the corner (YOLOX).
enum class ResizeMode { kAuto, kStretch, kLetterbox, kLetterboxTopLeft };

// How pixels become network input values: v = (pixel * scale - mean[c]) / std[c], channel c
// in the network's order (RGB when swap_rb), after resizing with `interpolation` (cv::InterpolationFlags).
struct InputNormalisation {
  double scale = 1.0 / 255.0;
  std::array<double, 3> mean{0, 0, 0};
  std::array<double, 3> std{1, 1, 1};
  bool swap_rb = true;
  int interpolation = 1;  // cv::INTER_LINEAR
  double pad_value = 114;  // letterbox border, in pixel units
  bool operator==(const InputNormalisation&) const = default;
};

struct DetectorOptions {
  std::filesystem::path darknet_cfg, darknet_weights;  // either these two ...
  std::filesystem::path onnx;                          // ... or an ONNX model
  std::filesystem::path names;  // class names, one a line, in output order; empty = the 80 COCO classes
  cv::Size input_size{0, 0};    // 0 = [net] width/height of the cfg, 640x640 for ONNX
  ResizeMode resize = ResizeMode::kAuto;
  OutputLayout layout = OutputLayout::kAuto;
  InputNormalisation normalisation;
  std::vector<int> strides;  // anchor-free heads (picodet, yolox); empty = the layout's usual ones
  int reg_max = 7;           // picodet: distance bins per side - 1
  std::string model_name;    // from a model description; names fitted score thresholds
  std::filesystem::path description;  // the model description JSON these options came from, if any
  cv::Size described_input_size{0, 0};  // the description's input size (fitted thresholds belong to it)
  float conf_threshold = 0.25f;
  // Per model class index (empty = conf_threshold for every class); see ApplyScoreThresholds.
  std::vector<float> class_thresholds;
  float nms_threshold = 0.45f;
  int max_detections = 100;  // per image, after NMS (COCO evaluates at most 100)
  // Model class indices to keep (empty = all). See ClassConfig::ClassIndices.
  std::vector<int> keep_classes;
  // Test-time augmentation: also run on the mirrored image (the two views are merged
  // by weighted box fusion, score = mean over the views); and/or on an n x n grid of
  // overlapping tiles besides the full frame (merged by class-wise NMS).
  bool flip_tta = false;
  int tiles = 0;
  double tile_overlap = 0.25;
  int threads = 0;  // OpenCV threads; 0 = leave OpenCV's setting
  void Check() const;
};

struct Detection {
  cv::Rect2f box;  // x, y, w, h in pixels of the input image (clipped to it)
  int class_index = 0;
  int category_id = 0;  // COCO id (or index + 1 for a model with custom names)
  float score = 0;
};

class Detector {
 public:
  // Loads the model; throws InputError naming the file when it is missing or
  // cannot be read/parsed, OptionsError for bad options.
  explicit Detector(const DetectorOptions& options);
  ~Detector();
  Detector(Detector&&) noexcept;
  Detector& operator=(Detector&&) noexcept;

  // Throws InputError for an empty image. Accepts 8-bit gray, BGR or BGRA.
  std::vector<Detection> Detect(const cv::Mat& image);
  // One forward pass for the whole batch (same result as Detect on each).
  std::vector<std::vector<Detection>> DetectBatch(const std::vector<cv::Mat>& images);

  const std::vector<eval::CocoCategory>& classes() const;
  cv::Size input_size() const;
  const DetectorOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The model's classes: its names file's (CategoriesForNames), else the 80 COCO classes.
std::vector<eval::CocoCategory> ModelClasses(const DetectorOptions& options);

// Reads a names file (one class a line). Throws InputError when empty or unreadable.
std::vector<std::string> ReadClassNames(const std::filesystem::path& path);
// Categories for model class names: COCO ids where a name (or its Darknet spelling:
// sofa, tvmonitor, diningtable, pottedplant, motorbike, aeroplane) is a COCO class,
// else index + 1.
std::vector<eval::CocoCategory> CategoriesForNames(const std::vector<std::string>& names);

// Draws boxes with "name score" labels, one colour per class.
cv::Mat DrawDetections(const cv::Mat& image, const std::vector<Detection>& detections,
                       const std::vector<eval::CocoCategory>& classes);

}  // namespace vitrine::detect
