#pragma once
// Delaunay triangulation of support points: our own sweep-hull (Delaunator-style)
// algorithm with exact integer predicates (delaunay.cc). Failures are reported as
// vitrine::Error, never by ending the process.
#include <array>
#include <vector>

#include <opencv2/core.hpp>

namespace vitrine::stereo {

// Vertex indices into the input, counter-clockwise in image coordinates (y down).
using Triangle = std::array<int, 3>;

// Triangulates `points` (duplicates are merged: the first occurrence is used).
// Fewer than 3 distinct or all collinear points give no triangles. Integral coordinates
// (|x|, |y| < 2^25) are used exactly; others are scaled by a power of two to a 2^25
// integer grid first (points that then coincide are merged). Co-circular points get one
// of the valid triangulations, deterministically. Output sorted (smallest index first).
std::vector<Triangle> DelaunayTriangulate(const std::vector<cv::Point2f>& points);

}  // namespace vitrine::stereo
