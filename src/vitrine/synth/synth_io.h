#pragma once
// Writes a rendered stereo pair in the layout of ../shared/data/stereo/<scene>/,
// so the same evaluation tools read real and synthetic scenes:
//
//   left.png, right.png     8-bit colour, rectified
//   gt.pfm, gt_right.pfm    float disparity of the left / right view (+inf = no GT, gt_scale 1)
//   nonocc.png              255 = left pixel visible in the right view (exact visibility test), 0 = skip
//   depth.png               left depth, TUM convention uint16 = metres * 5000 (0 = none)
//   depth.pfm               left depth in metres, float (+inf = none)
//   calib.yaml              StereoCalibration::Ideal of the rig (OpenCV FileStorage)
//   gt_preview.png          colour-mapped GT disparity with a legend (for people)
//   meta.json               same fields as the shared scenes plus focal, baseline, seed, ...
//
// Every file is written atomically; meta.json is written last, so a folder that has
// meta.json is complete.
#include <cstdint>
#include <string>

#include "vitrine/core/file_util.h"
#include "vitrine/synth/render.h"

namespace vitrine::synth {

struct StereoFolderInfo {
  std::string scene = "synthetic";  // "scene" field of meta.json
  std::string description;          // "dataset" field; empty: a generic description
  std::string texture = "rich";
  std::uint64_t seed = 0;
  int supersample = 1;
  double lighting_change = 0;  // right/left exposure difference used (right_gain - 1)
};

struct StereoFolderStats {
  double gt_min_px = 0, gt_max_px = 0;
  double gt_valid_pct = 0, nonocc_pct = 0;
};

StereoFolderStats ComputeStereoStats(const StereoScene& scene);

// Creates `dir` if needed and writes the files above. Returns the statistics in meta.json.
StereoFolderStats WriteStereoSceneFolder(const fs::path& dir, const StereoScene& scene, const StereoFolderInfo& info);

}  // namespace vitrine::synth
