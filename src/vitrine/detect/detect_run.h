#pragma once
// `vitrine detect`: run the detector over images or a video, write COCO results
// JSON (+ annotated images).
#include <filesystem>
#include <string>
#include <vector>

#include "vitrine/detect/detector.h"

namespace vitrine::detect {

// Most pixels one forward pass may hold (batch x views per image x input area): 64 Mpixel
// is a 768 MB input blob before the network's own activations.
constexpr double kMaxForwardPixels = 64.0 * (1 << 20);

struct DetectRunOptions {
  DetectorOptions detector;
  std::vector<std::string> inputs;  // image files/globs, or one video file
  std::filesystem::path output;     // COCO results JSON
  std::filesystem::path annotated_dir;  // optional: annotated PNG/JPG per image (or frame)
  // Optional instances JSON: image ids are taken from it by file name. Otherwise a
  // numeric file stem is the id (COCO style 000000123.jpg -> 123), else the 1-based index.
  std::filesystem::path ground_truth;
  int batch = 1;
  int video_stride = 1;  // every n-th frame of a video
  void Check() const;
};

struct DetectRunSummary {
  int images = 0;
  int detections = 0;
  double seconds = 0;
};

DetectRunSummary RunDetection(const DetectRunOptions& options);

bool IsVideoFile(const std::filesystem::path& path);

}  // namespace vitrine::detect
