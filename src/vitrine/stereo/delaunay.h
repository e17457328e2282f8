#pragma once
// Delaunay triangulation of support points (cv::Subdiv2D underneath). Failures are
// reported as vitrine::Error, never by ending the process.
#include <array>
#include <vector>

#include <opencv2/core.hpp>

namespace vitrine::stereo {

// Vertex indices into the input, counter-clockwise in image coordinates (y down).
using Triangle = std::array<int, 3>;

// Triangulates `points` (duplicates are merged: the first occurrence is used).
// Fewer than 3 distinct or all collinear points give no triangles.
std::vector<Triangle> DelaunayTriangulate(const std::vector<cv::Point2f>& points);

}  // namespace vitrine::stereo
