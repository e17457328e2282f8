#pragma once
// S-ELAS: the complete stereo matcher. ELAS (support points, Delaunay plane prior,
// candidate grid, dense MAP matching, left/right check, small-segment removal, gap
// interpolation, adaptive mean / median) plus the S improvements: MSRCR illumination
// normalisation, discontinuity-aware hole filling and edge-preserving smoothing.
//
// Output: CV_32F disparity of the left image (and of the right one when asked),
// +inf = no estimate. Deterministic: bit-identical for any thread count.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "vitrine/core/file_util.h"
#include "vitrine/stereo/delaunay.h"
#include "vitrine/stereo/elas.h"
#include "vitrine/stereo/hole_filling.h"
#include "vitrine/stereo/msrcr.h"
#include "vitrine/stereo/support_points.h"

namespace vitrine::stereo {

struct SElasOptions {
  int disp_min = 0;
  int disp_max = 127;  // inclusive

  // ELAS
  double descriptor_scale = 0.5;   // Sobel response -> descriptor byte factor
  SupportOptions support;          // its disp_min/disp_max are taken from above
  bool remove_redundant = false;   // drop supports inside constant-disparity runs (fewer triangles, less accurate prior)
  bool add_corners = false;        // supports at the image corners (extrapolates the prior)
  int grid_size = 20;              // candidate grid cell size in px
  int candidate_radius = 1;        // support disparities widened by this in the grid
  DenseMatchOptions dense;         // its disp_min/disp_max are taken from above
  float lr_threshold = 2;          // dense left/right check in px (< 0: no check)
  int speckle_size = 200;          // segments smaller than this are removed (0: off)
  float speckle_similarity = 1;    // px
  int ipol_gap_width = 3;          // ELAS gap interpolation along rows/columns (0: off)
  float ipol_discontinuity = 3;    // px
  bool adaptive_mean = true;
  int mean_radius = 3;
  double mean_sigma = 4;           // intensity scale of the weights
  float mean_max_diff = 2;         // px
  bool median = false;
  int median_radius = 1;

  // S improvements
  bool msrcr = false;
  MsrcrOptions msrcr_options;
  bool hole_fill = false;
  HoleFillOptions hole;            // max_run 0 = fill everything (dense)
  bool edge_smoothing = false;
  int smooth_radius = 3;
  double smooth_sigma = 12;

  bool check_rectification = true;  // estimate vertical disparity, warn when rows do not align
  double rectification_tolerance_px = 1.5;
  bool compute_right = false;       // return the right map (post-processed like the left one)
  int threads = 0;                  // <= 0: all cores

  void Check() const;
};

// "robotics" (sparse, confident pixels only), "dense" or "middlebury" (100 % density).
SElasOptions SElasPreset(std::string_view name);
std::vector<std::string> SElasPresetNames();

// Every tunable parameter by name (e.g. "support.uniqueness", "beta", "hole.max_run").
struct ParamInfo {
  std::string name;
  std::string value;  // current value as text
  std::string type;   // int, float, bool
};
std::vector<ParamInfo> ListParams(const SElasOptions& options);
// Sets one parameter from text; throws OptionsError for unknown names or bad values.
void SetParam(SElasOptions& options, std::string_view name, std::string_view value);
// "name=value"
void SetParamAssignment(SElasOptions& options, std::string_view assignment);
// YAML (OpenCV FileStorage) map of name: value; an optional "preset" key is applied first.
void LoadParamsYaml(const fs::path& path, SElasOptions& options);
// The same, from the file's text (`name` is used in error messages).
void ParseParamsYaml(const std::string& text, const std::string& name, SElasOptions& options);

struct RectificationReport {
  bool checked = false;
  int matches = 0;             // feature matches used
  double median_dy = 0;        // median vertical offset right - left, px
  double inlier_fraction = 0;  // share of matches with |dy - 0| <= tolerance
  bool rectified = true;
  std::string message;
};

// Sparse ORB matches between the views; rows are aligned when the vertical offsets
// cluster at 0.
RectificationReport CheckRectification(const cv::Mat& left_gray, const cv::Mat& right_gray, double tolerance_px = 1.5);

struct SElasResult {
  cv::Mat1f left;   // disparity of the left image
  cv::Mat1f right;  // of the right image (empty unless compute_right)
  std::vector<SupportPoint> supports;   // left view, after removal
  std::vector<Triangle> triangles;      // of `supports` (left view; corners appended when used)
  std::vector<SupportPoint> triangulated_points;  // the vertices `triangles` index
  std::vector<std::pair<std::string, double>> stage_ms;      // wall time per stage
  std::vector<std::pair<std::string, double>> stage_cpu_ms;  // CPU time of the calling thread per stage
                                                             // (= the stage's CPU time with threads = 1)
  std::vector<std::string> warnings;
  RectificationReport rectification;
  double Density() const;  // share of valid left pixels
};

// Most pixels per view S-ELAS takes: `vitrine stereo` peaks at about 210 bytes a pixel
// (222 MB at 1024 x 1024), so 16 Mpixel is some 3.5 GB.
constexpr std::int64_t kMaxSElasPixels = std::int64_t{16} << 20;

// The input checks of ComputeSElas, with the images' names (paths) for the messages:
// 8-bit grey/colour, at least 16x16, the same size, at most kMaxSElasPixels, wider
// than the smallest disparity.
void CheckSElasInputs(const cv::Mat& left, const cv::Mat& right, const SElasOptions& options, const std::string& left_name,
                      const std::string& right_name);

// left/right: 8-bit grey or BGR, same size. Throws InputError for bad input.
SElasResult ComputeSElas(const cv::Mat& left, const cv::Mat& right, const SElasOptions& options);

// The same as an object that keeps its large buffers between calls (video streams):
// results are identical to ComputeSElas.
// Copies share only the options (each copy has its own buffers); one object must not run
// Compute from two threads at once.
class SElasMatcher {
 public:
  explicit SElasMatcher(const SElasOptions& options);
  SElasMatcher(const SElasMatcher& other);
  SElasMatcher& operator=(const SElasMatcher& other);
  SElasMatcher(SElasMatcher&&) noexcept;
  SElasMatcher& operator=(SElasMatcher&&) noexcept;
  ~SElasMatcher();
  SElasResult Compute(const cv::Mat& left, const cv::Mat& right);
  const SElasOptions& options() const { return options_; }

 private:
  struct Buffers;
  SElasOptions options_;
  std::unique_ptr<Buffers> buffers_;
};

}  // namespace vitrine::stereo
