#include "vitrine/core/camera.h"

#include "vitrine/core/error.h"

namespace vitrine {

PinholeCamera PinholeCamera::FromK(const cv::Mat& K, cv::Size size) {
  cv::Mat_<double> k;
  K.convertTo(k, CV_64F);
  PinholeCamera c;
  c.fx = k(0, 0);
  c.fy = k(1, 1);
  c.cx = k(0, 2);
  c.cy = k(1, 2);
  c.width = size.width;
  c.height = size.height;
  return c;
}

void PinholeCamera::Check(const std::string& what) const {
  ProblemList problems(what);
  problems.Require(fx > 0 && fy > 0, "focal lengths must be positive");
  problems.Require(width > 0 && height > 0, "image size must be positive");
  problems.ThrowIfAny();
}

}  // namespace vitrine
