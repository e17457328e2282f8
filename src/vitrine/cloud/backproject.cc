#include "vitrine/cloud/backproject.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::cloud {
namespace {

cv::Mat AsFloatDisparity(const cv::Mat& disparity) {
  if (disparity.empty()) throw InputError("disparity", "empty image");
  if (disparity.channels() != 1) throw InputError("disparity", "must have one channel");
  if (disparity.type() == CV_32F) return disparity;
  cv::Mat out;
  if (disparity.type() == CV_16S) {
    // SGBM fixed point: value / 16; negative = invalid.
    disparity.convertTo(out, CV_32F, 1.0 / 16.0);
    return out;
  }
  disparity.convertTo(out, CV_32F);
  return out;
}

cv::Mat AsFloatDepth(const cv::Mat& depth) {
  if (depth.empty()) throw InputError("depth", "empty image");
  if (depth.channels() != 1) throw InputError("depth", "must have one channel");
  if (depth.type() == CV_32F) return depth;
  cv::Mat out;
  if (depth.type() == CV_16U) {
    depth.convertTo(out, CV_32F, 1e-3);  // millimetres
  } else if (depth.type() == CV_64F) {
    depth.convertTo(out, CV_32F);
  } else {
    throw InputError("depth", "must be CV_32F metres or CV_16U millimetres");
  }
  return out;
}

void CheckAux(const cv::Mat& image, const cv::Mat& color, const cv::Mat& mask, const char* what) {
  if (!color.empty()) {
    if (color.size() != image.size()) {
      throw InputError("colour image", fmt::format("size {}x{} differs from the {} map's {}x{}", color.cols,
                                                   color.rows, what, image.cols, image.rows));
    }
    if (color.depth() != CV_8U || (color.channels() != 1 && color.channels() != 3 && color.channels() != 4)) {
      throw InputError("colour image", "must be 8-bit grey, BGR or BGRA");
    }
  }
  if (!mask.empty()) {
    if (mask.size() != image.size()) {
      throw InputError("mask", fmt::format("size {}x{} differs from the {} map's {}x{}", mask.cols, mask.rows, what,
                                           image.cols, image.rows));
    }
    if (mask.type() != CV_8UC1) throw InputError("mask", "must be 8-bit single channel");
  }
}

inline Rgb ColorAt(const cv::Mat& color, int v, int u) {
  const std::uint8_t* p = color.ptr<std::uint8_t>(v) + static_cast<std::size_t>(u) * color.channels();
  if (color.channels() == 1) return {p[0], p[0], p[0]};
  return {p[2], p[1], p[0]};
}

}  // namespace

void BackprojectOptions::Check() const {
  ProblemList problems("back-projection options");
  problems.Require(min_depth >= 0 && std::isfinite(min_depth), "min_depth must be >= 0");
  problems.Require(max_depth > min_depth, "max_depth must be > min_depth");
  problems.Require(stride >= 1, "stride must be >= 1");
  problems.ThrowIfAny();
}

cv::Mat DisparityToDepth(const cv::Mat& disparity, double focal_px, double baseline) {
  if (!(focal_px > 0) || !std::isfinite(focal_px)) throw OptionsError("focal length must be > 0");
  if (!(std::abs(baseline) > 0) || !std::isfinite(baseline)) throw OptionsError("baseline must be != 0");
  const cv::Mat d = AsFloatDisparity(disparity);
  const float fb = static_cast<float>(focal_px * std::abs(baseline));
  cv::Mat depth(d.size(), CV_32F);
  for (int v = 0; v < d.rows; ++v) {
    const float* in = d.ptr<float>(v);
    float* out = depth.ptr<float>(v);
    for (int u = 0; u < d.cols; ++u) {
      const float di = in[u];
      out[u] = (std::isfinite(di) && di > 0) ? fb / di : 0.0f;
    }
  }
  return depth;
}

PointCloud DepthToCloud(const cv::Mat& depth_in, const cv::Mat& color, const PinholeCamera& camera,
                        const BackprojectOptions& options, const cv::Mat& mask,
                        const Eigen::Isometry3d& world_from_camera) {
  PointCloud cloud;
  DepthToCloudInto(depth_in, color, camera, options, mask, world_from_camera, cloud);
  return cloud;
}

DepthBackprojector::DepthBackprojector(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                                       const BackprojectOptions& options, const cv::Mat& mask,
                                       const Eigen::Isometry3d& world_from_camera) {
  options.Check();
  camera.Check();
  depth_ = AsFloatDepth(depth);
  CheckAux(depth_, color, mask, "depth");
  if (options.colors) color_ = color;
  mask_ = mask;
  R_ = world_from_camera.linear().cast<float>();
  t_ = world_from_camera.translation().cast<float>();
  inv_fx_ = static_cast<float>(1.0 / camera.fx);
  inv_fy_ = static_cast<float>(1.0 / camera.fy);
  cx_ = static_cast<float>(camera.cx);
  cy_ = static_cast<float>(camera.cy);
  zlo_ = std::max(static_cast<float>(options.min_depth), std::numeric_limits<float>::denorm_min());  // z > 0 too
  zmax_ = static_cast<float>(options.max_depth);
  stride_ = options.stride;
  rows_ = (depth_.rows + stride_ - 1) / stride_;
}

// Calls body(step) with the column step as a compile-time 1 when every pixel is taken:
// the loops then have unit stride, which the compiler vectorises.
template <typename Body>
void WithColumnStep(int step, Body&& body) {
  if (step == 1) {
    body(std::integral_constant<int, 1>{});
  } else {
    body(step);
  }
}

void DepthBackprojector::KeepRow(int r, std::vector<std::uint8_t>& keep) const {
  const int n = columns();
  keep.resize(n);
  const int v = r * stride_;
  const float* z_row = depth_.ptr<float>(v);
  const std::uint8_t* m_row = mask_.empty() ? nullptr : mask_.ptr<std::uint8_t>(v);
  std::uint8_t* k = keep.data();
  const float zlo = zlo_, zmax = zmax_;
  WithColumnStep(stride_, [&](auto step) {
    for (int i = 0; i < n; ++i) k[i] = static_cast<std::uint8_t>(KeepsDepth(z_row[i * step], zlo, zmax));
    if (m_row) {
      for (int i = 0; i < n; ++i) k[i] &= static_cast<std::uint8_t>(m_row[i * step] != 0);
    }
  });
}

void DepthToCloudInto(const cv::Mat& depth, const cv::Mat& color, const PinholeCamera& camera,
                      const BackprojectOptions& options, const cv::Mat& mask,
                      const Eigen::Isometry3d& world_from_camera, PointCloud& cloud) {
  const DepthBackprojector frame(depth, color, camera, options, mask, world_from_camera);
  cloud.normals.clear();
  // Two parallel passes over bands of rows: count each band's points, then write them at
  // their offsets. The order is row by row whatever the thread count.
  constexpr int kBandRows = 16;
  const int rows = frame.rows();
  const int bands = (rows + kBandRows - 1) / kBandRows;
  std::vector<std::size_t> offset(bands + 1, 0);
  ParallelFor(bands, 0, [&](int begin, int end) {
    std::vector<std::uint8_t> keep;
    for (int b = begin; b < end; ++b) {
      std::size_t n = 0;
      for (int r = b * kBandRows; r < std::min(rows, (b + 1) * kBandRows); ++r) {
        frame.KeepRow(r, keep);
        for (const std::uint8_t k : keep) n += k;
      }
      offset[b + 1] = n;
    }
  }, 4);
  for (int b = 0; b < bands; ++b) offset[b + 1] += offset[b];
  cloud.points.resize(offset[bands]);
  cloud.colors.resize(frame.with_color() ? offset[bands] : 0);
  ParallelFor(bands, 0, [&](int begin, int end) {
    const bool with_color = frame.with_color();
    for (int b = begin; b < end; ++b) {
      std::size_t i = offset[b];
      for (int r = b * kBandRows; r < std::min(rows, (b + 1) * kBandRows); ++r) {
        frame.ForEachKept(r, [&](int, simd::F4 p, simd::F4 c) {
          cloud.points[i] = Eigen::Vector3f(p[0], p[1], p[2]);
          if (with_color) {  // the colours are whole numbers 0..255
            cloud.colors[i] = {static_cast<std::uint8_t>(c[0]), static_cast<std::uint8_t>(c[1]), static_cast<std::uint8_t>(c[2])};
          }
          ++i;
        });
      }
    }
  }, 4);
}

PointCloud DisparityToCloud(const cv::Mat& disparity_in, const cv::Mat& color, const cv::Mat& Q_in,
                            const BackprojectOptions& options, const cv::Mat& mask) {
  options.Check();
  if (Q_in.rows != 4 || Q_in.cols != 4) throw InputError("Q", "must be a 4x4 matrix");
  cv::Matx44d Q;
  Q_in.convertTo(cv::Mat(4, 4, CV_64F, Q.val), CV_64F);
  const cv::Mat d = AsFloatDisparity(disparity_in);
  CheckAux(d, color, mask, "disparity");
  const bool with_color = options.colors && !color.empty();
  PointCloud cloud;
  cloud.points.reserve(d.total() / (options.stride * options.stride) + 1);
  for (int v = 0; v < d.rows; v += options.stride) {
    const float* d_row = d.ptr<float>(v);
    const std::uint8_t* m_row = mask.empty() ? nullptr : mask.ptr<std::uint8_t>(v);
    for (int u = 0; u < d.cols; u += options.stride) {
      const double di = d_row[u];
      if (!(std::isfinite(di) && di > 0)) continue;
      if (m_row && !m_row[u]) continue;
      const double X = Q(0, 0) * u + Q(0, 1) * v + Q(0, 2) * di + Q(0, 3);
      const double Y = Q(1, 0) * u + Q(1, 1) * v + Q(1, 2) * di + Q(1, 3);
      const double Z = Q(2, 0) * u + Q(2, 1) * v + Q(2, 2) * di + Q(2, 3);
      const double W = Q(3, 0) * u + Q(3, 1) * v + Q(3, 2) * di + Q(3, 3);
      if (W == 0) continue;
      const double z = Z / W;
      if (!(z >= options.min_depth && z <= options.max_depth)) continue;
      cloud.points.emplace_back(static_cast<float>(X / W), static_cast<float>(Y / W), static_cast<float>(z));
      if (with_color) cloud.colors.push_back(ColorAt(color, v, u));
    }
  }
  return cloud;
}

}  // namespace vitrine::cloud
