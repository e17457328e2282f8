#pragma once
// ELAS (Geiger, Roser, Urtasun, ACCV 2010) dense stage: a piecewise-planar prior from
// the Delaunay triangulation of the support points, a candidate grid of support
// disparities, and per-pixel MAP matching
//   E(d) = SAD(f_ref, f_other(d)) - log(gamma + exp(-(d - mu)^2 / (2 sigma^2))) / beta
// over the disparities near the plane mu(u, v) and the candidates of the pixel's cell.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "vitrine/stereo/delaunay.h"
#include "vitrine/stereo/descriptor.h"
#include "vitrine/stereo/support_points.h"

namespace vitrine::stereo {

// Disparity plane d = a*u + b*v + c of each triangle, and which triangle covers each pixel.
struct PlanePrior {
  std::vector<cv::Vec3f> planes;
  cv::Mat1i triangle;  // -1 where no triangle covers the pixel
};

// Plane through the three vertices of each triangle.
std::vector<cv::Vec3f> ComputePlanes(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles);

// Triangle index per pixel (pixel centres inside or on the edge; later triangles win on shared edges).
cv::Mat1i RasterizeTriangles(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles,
                             cv::Size size);

PlanePrior BuildPlanePrior(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size);
// The same into `out`, reusing its raster memory when the size matches.
void BuildPlanePrior(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size,
                     PlanePrior& out);
// Rasterises into `id` (reused when the size matches).
void RasterizeTriangles(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size,
                        cv::Mat1i& id);

// Per cell of cell_size^2 pixels: the sorted disparities of supports in the cell and its
// 8 neighbours, each widened by +-radius.
struct CandidateGrid {
  int cell_size = 20;
  int cols = 0, rows = 0;
  std::vector<std::vector<int16_t>> cells;
  const std::vector<int16_t>& At(int u, int v) const { return cells[(v / cell_size) * cols + u / cell_size]; }
};

CandidateGrid BuildCandidateGrid(const std::vector<SupportPoint>& points, cv::Size size, int cell_size, int radius,
                                 int disp_min, int disp_max);
// Every cell holds the whole range (fallback when there are too few supports).
CandidateGrid FullRangeCandidateGrid(cv::Size size, int cell_size, int disp_min, int disp_max);

struct DenseMatchOptions {
  int disp_min = 0;
  int disp_max = 63;        // inclusive
  int match_texture = 1;    // pixels whose descriptor texture is lower stay invalid
  double beta = 0.02;       // image likelihood exp(-beta * SAD)
  double gamma = 3;         // uniform part of the prior
  double sigma = 1;         // std. dev. of the plane prior in px
  int plane_radius = 2;     // disparities within +-plane_radius of the plane are tried
  bool subpixel = true;     // V-fit of the energies around the minimum
  void Check() const;
};

// Dense MAP disparities of the reference view (ref_is_left: other pixel at u - d,
// else at u + d). +inf where no estimate. Rows in parallel; deterministic.
// The AVX2 kernel (chosen at run time) evaluates 8 candidates per step and gives the
// same result as the scalar one.
cv::Mat1f DenseMatch(const DescriptorImage& ref, const DescriptorImage& other, bool ref_is_left, const PlanePrior& prior,
                     const CandidateGrid& grid, const DenseMatchOptions& options, int threads = 1);
// The same into `out`, reusing its memory when the size matches.
void DenseMatch(const DescriptorImage& ref, const DescriptorImage& other, bool ref_is_left, const PlanePrior& prior,
                const CandidateGrid& grid, const DenseMatchOptions& options, cv::Mat1f& out, int threads = 1);

}  // namespace vitrine::stereo
