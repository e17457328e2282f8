#pragma once
// ELAS stage 1: sparse support points. Candidates on a regular grid are matched over
// the whole disparity range; a match is kept when it is textured, unique (best cost
// clearly below the second best) and left/right consistent. Inconsistent (isolated)
// and redundant (interior of a constant-disparity run) supports are then removed.
#include <vector>

#include "vitrine/stereo/descriptor.h"

namespace vitrine::stereo {

struct SupportPoint {
  int u = 0, v = 0;  // pixel in the image the point belongs to
  float d = 0;       // disparity
};

struct SupportOptions {
  int disp_min = 0;             // smallest disparity searched
  int disp_max = 63;            // largest disparity searched (inclusive)
  int step = 5;                 // grid spacing of candidate points in pixels
  int texture = 10;             // minimum descriptor texture of a candidate
  double uniqueness = 0.9;      // keep when best cost < uniqueness * second best (|d - best| > 1)
  int lr_threshold = 2;         // max |d_left - d_right| of the left/right check
  int incon_window = 5;         // inconsistency check: neighbourhood radius in grid steps
  int incon_threshold = 5;      // neighbours within this disparity difference support a point
  int incon_min_support = 5;    // fewer supporting neighbours -> removed
  int redun_max_dist = 5;       // redundancy check: search distance in grid steps
  int redun_threshold = 1;      // a neighbour within this disparity difference is "the same"
  void Check() const;
};

// Grid of support disparities: cell (i, j) is pixel (offset + j*step, offset + i*step);
// negative = no support there.
struct SupportGrid {
  int step = 5;
  int offset = 0;
  cv::Mat1f disp;
  std::vector<SupportPoint> ToPoints() const;
  int Count() const;
};

// Matches the grid candidates of the left image (rows in parallel; deterministic).
SupportGrid MatchSupportGrid(const DescriptorImage& left, const DescriptorImage& right, const SupportOptions& options,
                             int threads = 1);

// Removes supports with fewer than incon_min_support similar neighbours. Returns how many.
int RemoveInconsistentSupports(SupportGrid& grid, const SupportOptions& options);
// Removes supports that have a similar neighbour on both sides horizontally or vertically.
int RemoveRedundantSupports(SupportGrid& grid, const SupportOptions& options);

// Adds the four image corners with the disparity of the nearest support (no-op when empty).
void AddCornerSupports(std::vector<SupportPoint>& points, int width, int height);

// The support points seen from the right image: (u - d, v, d), clamped to the image.
std::vector<SupportPoint> ToRightView(const std::vector<SupportPoint>& left_points, int width);

}  // namespace vitrine::stereo
