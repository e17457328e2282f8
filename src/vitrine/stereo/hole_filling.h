#pragma once
// Filling runs of invalid disparities (+inf) along rows or columns.
//
// The S-ELAS rule: for a run bounded by valid disparities d_l and d_r, fill with
// (d_l + d_r) / 2 when |d_l - d_r| < discontinuity_threshold (same surface), else with
// min(d_l, d_r) (a depth discontinuity: the hole is most likely occluded background).
// ELAS's gap interpolation is the same rule restricted to short runs.
#include <opencv2/core.hpp>

namespace vitrine::stereo {

struct HoleFillOptions {
  double discontinuity_threshold = 3.0;  // px
  int max_run = 0;            // runs longer than this stay invalid; 0 = no limit
  bool fill_borders = false;  // runs touching the image border take their one valid neighbour
  void Check() const;
};

// Fills along rows (rows in parallel). Returns the number of pixels filled.
int FillHolesAlongRows(cv::Mat1f& disparity, const HoleFillOptions& options, int threads = 1);
// Same along columns (blocks of columns in parallel, each walked row by row).
int FillHolesAlongColumns(cv::Mat1f& disparity, const HoleFillOptions& options, int threads = 1);

}  // namespace vitrine::stereo
