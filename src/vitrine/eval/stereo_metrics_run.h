#pragma once
// `vitrine eval stereo`: runs stereo methods (or reads their precomputed
// disparities) on scenes with ground truth and tabulates the metrics.
// The eval module knows no matcher: the caller registers them by name (the CLI
// registers OpenCV's and S-ELAS), which keeps eval free of stereo dependencies.
#include <functional>
#include <limits>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/eval/stereo_dataset.h"
#include "vitrine/eval/stereo_metrics.h"

namespace vitrine::eval {

// A matcher: left/right images as stored in the scene (8/16-bit, grey or BGR) and the
// scene's exclusive disparity bound -> CV_32FC1 left disparity, +inf = no estimate.
using StereoMatcherFn = std::function<cv::Mat(const cv::Mat& left, const cv::Mat& right, int max_disp)>;

class StereoMethodRegistry {
 public:
  // Throws Error when `name` is already registered or empty.
  void Add(const std::string& name, const std::string& description, StereoMatcherFn matcher);
  // nullptr when unknown.
  const StereoMatcherFn* Find(const std::string& name) const;
  std::vector<std::string> Names() const;  // in registration order
  // "name: description" lines, for --help and error messages.
  std::string Describe() const;

 private:
  struct Entry {
    std::string name, description;
    StereoMatcherFn matcher;
  };
  std::vector<Entry> entries_;
};

// One column of the comparison: either a matcher to run or precomputed files.
struct StereoEvalMethod {
  std::string name;
  StereoMatcherFn matcher;          // run this, or (when empty) ...
  std::string disparity_pattern;    // ... read this file; "{scene}" is replaced by the scene name
};

// Parses "name=pattern" (for --disp). Throws OptionsError when malformed.
StereoEvalMethod ParsePrecomputedMethod(const std::string& spec);
// `pattern` with every "{scene}" replaced by `scene`.
fs::path ExpandDisparityPattern(const std::string& pattern, const std::string& scene);

struct StereoEvalOptions {
  fs::path error_map_dir;           // non-empty: write <scene>_<method>_error.png / _disp.png (+ <scene>_gt.png)
  fs::path save_disparity_dir;      // non-empty: write <scene>_<method>.pfm
  double error_map_threshold_px = 2.0;
  int repeat = 1;                   // runs per matcher and scene; the median time is reported
  bool progress = true;
  StereoMetricsOptions metrics;
  void Check() const;
};

struct StereoEvalRow {
  std::string scene, method, mask;  // mask: "nonocc" or "all"; scene "mean" for the averages
  int width = 0, height = 0, max_disp = 0;
  StereoMetrics metrics;
  double time_ms = std::numeric_limits<double>::quiet_NaN();  // NaN: precomputed
};

struct StereoEvalResult {
  std::vector<StereoEvalRow> rows;   // scene-major, methods in the given order
  std::vector<StereoEvalRow> means;  // one per method (scene "mean"; time = mean time)
};

// Throws InputError for unreadable scenes / disparity files, Error when a matcher
// returns something that is not a CV_32FC1 map of the scene's size.
StereoEvalResult RunStereoEvaluation(const std::vector<fs::path>& scene_dirs,
                                     const std::vector<StereoEvalMethod>& methods, const StereoEvalOptions& options);

// Aligned text table (per-scene rows, then the means).
std::string FormatStereoEvalTable(const StereoEvalResult& result);
// CSV with a header; per-scene rows then "mean" rows; NaN written as empty fields.
std::string FormatStereoEvalCsv(const StereoEvalResult& result);

}  // namespace vitrine::eval
