#pragma once
// Reader for stereo scenes with ground truth in the layout of
// ../shared/data/stereo/README.md (also written by `vitrine synth`):
//   <scene>/left.png right.png gt.png|gt.pfm [gt_right.*] [nonocc.png] meta.json
// meta.json gives the GT encoding (gt_scale, gt_invalid) and the search range (max_disp).
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"

namespace vitrine::eval {

// Largest search range a scene may ask for (max_disp, or its largest GT disparity + 1):
// S-ELAS searches at most 1024 disparities.
constexpr int kMaxSceneDisparities = 1024;

struct StereoScene {
  std::string name;      // meta "scene", else the folder name
  fs::path dir;
  std::string dataset;   // meta "dataset" (provenance), may be empty
  cv::Mat left, right;   // 8-bit images as stored (BGR or grey)
  cv::Mat gt;            // CV_32FC1 disparity of the left image in pixels, +inf = no GT
  cv::Mat gt_right;      // same for the right image; empty when the scene has none
  cv::Mat nonocc;        // CV_8UC1, 255 = evaluate, 0 = skip; empty when the scene has no mask
  int max_disp = 0;      // exclusive upper bound on disparity (the search range)

  // Pixels that count in the metrics: valid GT, and inside the mask when there is one.
  cv::Mat EvaluationMask() const;
  // "nonocc" when the scene has a mask, else "all" (as in BASELINES.md).
  std::string MaskName() const { return nonocc.empty() ? "all" : "nonocc"; }
};

// Reads one scene folder. Every problem (missing or corrupt file, malformed or
// inconsistent meta.json, images of different sizes) throws InputError naming the file.
StereoScene ReadStereoScene(const fs::path& dir);

// Decodes a stored GT disparity file: PNG (8/16-bit, one channel; value / gt_scale,
// `invalid` = no GT) or PFM (value / gt_scale; non-finite or `invalid` = no GT).
// Negative disparities are rejected (InputError).
cv::Mat ReadGroundTruthDisparity(const fs::path& path, double gt_scale, double invalid);

// The scene folders named by `paths`: a folder with meta.json is a scene; a folder
// without one is searched one level down for scene folders (sorted naturally).
// Throws InputError for a path that is neither.
std::vector<fs::path> FindStereoScenes(const std::vector<fs::path>& paths);

}  // namespace vitrine::eval
