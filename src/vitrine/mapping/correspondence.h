#pragma once
// Image -> floor correspondences: pixel (u, v) of an object's floor contact point
// and its floor-plan coordinates (X, Y), e.g. metres.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"

namespace vitrine::mapping {

struct Correspondence {
  Eigen::Vector2d image = Eigen::Vector2d::Zero();  // (u, v) pixels
  Eigen::Vector2d floor = Eigen::Vector2d::Zero();  // (X, Y) floor plan
};
using Correspondences = std::vector<Correspondence>;

// CSV with a header naming at least the columns u, v, X, Y (any order, extra
// columns ignored, '#' lines and blank lines skipped). Throws InputError naming
// the file and line for malformed rows, and when there is no data row.
Correspondences ReadCorrespondencesCsv(const fs::path& path);
// Same, from text (`name` is used in error messages).
Correspondences ParseCorrespondencesCsv(const std::string& text, const std::string& name);
// Writes u,v,X,Y with full precision, atomically.
void WriteCorrespondencesCsv(const fs::path& path, const Correspondences& data);

// Throws InputError naming `what` when there are fewer than `min_points`
// correspondences or when the image or floor points are (nearly) collinear,
// so that no 2-D mapping can be determined.
void RequireNonDegenerate(const Correspondences& data, std::size_t min_points, const std::string& what);

}  // namespace vitrine::mapping
