#include "vitrine/eval/stereo_metrics.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "vitrine/core/error.h"

namespace vitrine::eval {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
double Percent(long long part, long long whole) { return whole > 0 ? 100.0 * part / whole : kNaN; }
}  // namespace

void StereoMetricsOptions::Check() const {
  ProblemList problems("stereo metrics options");
  problems.Require(d1_abs_px >= 0, "d1_abs_px must be >= 0");
  problems.Require(d1_rel >= 0, "d1_rel must be >= 0");
  problems.ThrowIfAny();
}

double StereoMetrics::Bad(double threshold) const {
  for (std::size_t k = 0; k < kBadThresholds.size(); ++k) {
    if (kBadThresholds[k] == threshold) return bad_pct[k];
  }
  throw Error(fmt::format("StereoMetrics: no bad-{} metric", threshold));
}

StereoMetrics ComputeStereoMetrics(const cv::Mat& disparity, const cv::Mat& gt, const cv::Mat& mask,
                                   const StereoMetricsOptions& options) {
  options.Check();
  if (disparity.type() != CV_32FC1 || gt.type() != CV_32FC1) {
    throw Error("ComputeStereoMetrics: disparity and GT must be CV_32FC1");
  }
  if (disparity.size() != gt.size() || (!mask.empty() && mask.size() != gt.size())) {
    throw Error(fmt::format("ComputeStereoMetrics: sizes differ (disparity {}x{}, GT {}x{}, mask {}x{})", disparity.cols,
                            disparity.rows, gt.cols, gt.rows, mask.cols, mask.rows));
  }
  if (!mask.empty() && mask.type() != CV_8UC1) throw Error("ComputeStereoMetrics: mask must be CV_8UC1");

  constexpr std::size_t kT = kBadThresholds.size();
  std::array<long long, kT> bad{};
  long long d1 = 0, in_mask = 0, in_mask_est = 0, estimated = 0;
  double sum_abs = 0, sum_sq = 0;
  for (int r = 0; r < gt.rows; ++r) {
    const float* d = disparity.ptr<float>(r);
    const float* g = gt.ptr<float>(r);
    const uchar* m = mask.empty() ? nullptr : mask.ptr<uchar>(r);
    for (int c = 0; c < gt.cols; ++c) {
      const bool has_estimate = std::isfinite(d[c]);
      estimated += has_estimate;
      const bool evaluate = m ? m[c] != 0 : std::isfinite(g[c]);
      if (!evaluate) continue;
      if (!std::isfinite(g[c])) throw Error("ComputeStereoMetrics: mask includes a pixel without GT");
      ++in_mask;
      if (!has_estimate) {
        for (auto& b : bad) ++b;
        ++d1;
        continue;
      }
      ++in_mask_est;
      const double e = std::abs(static_cast<double>(d[c]) - g[c]);
      sum_abs += e;
      sum_sq += e * e;
      for (std::size_t k = 0; k < kT; ++k) bad[k] += e > kBadThresholds[k];
      d1 += e > options.d1_abs_px && e > options.d1_rel * g[c];
    }
  }
  StereoMetrics m;
  for (std::size_t k = 0; k < kT; ++k) m.bad_pct[k] = Percent(bad[k], in_mask);
  m.d1_pct = Percent(d1, in_mask);
  m.avg_err_px = in_mask_est > 0 ? sum_abs / in_mask_est : kNaN;
  m.rms_px = in_mask_est > 0 ? std::sqrt(sum_sq / in_mask_est) : kNaN;
  m.mask_pixels = in_mask;
  m.mask_estimated = in_mask_est;
  m.image_pixels = static_cast<long long>(gt.rows) * gt.cols;
  m.image_estimated = estimated;
  m.density_pct = Percent(estimated, m.image_pixels);
  return m;
}

StereoMetrics MeanStereoMetrics(const std::vector<StereoMetrics>& per_scene) {
  StereoMetrics mean;
  auto average = [&](auto get) {
    double sum = 0;
    int n = 0;
    for (const StereoMetrics& s : per_scene) {
      const double v = get(s);
      if (std::isnan(v)) continue;
      sum += v;
      ++n;
    }
    return n > 0 ? sum / n : kNaN;
  };
  for (std::size_t k = 0; k < kBadThresholds.size(); ++k) {
    mean.bad_pct[k] = average([k](const StereoMetrics& s) { return s.bad_pct[k]; });
  }
  mean.avg_err_px = average([](const StereoMetrics& s) { return s.avg_err_px; });
  mean.rms_px = average([](const StereoMetrics& s) { return s.rms_px; });
  mean.d1_pct = average([](const StereoMetrics& s) { return s.d1_pct; });
  mean.density_pct = average([](const StereoMetrics& s) { return s.density_pct; });
  for (const StereoMetrics& s : per_scene) {
    mean.mask_pixels += s.mask_pixels;
    mean.mask_estimated += s.mask_estimated;
    mean.image_pixels += s.image_pixels;
    mean.image_estimated += s.image_estimated;
  }
  return mean;
}

}  // namespace vitrine::eval
