#include "vitrine/stereo/msrcr.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::stereo {
namespace {

// Gaussian blur with large sigma, done on a downscaled copy (the surround is smooth,
// so this loses nothing visible and keeps sigma 250 affordable).
cv::Mat LargeBlur(const cv::Mat& src, double sigma) {
  const double factor = std::max(1.0, std::floor(sigma / 8.0));
  if (factor <= 1.0) {
    cv::Mat out;
    cv::GaussianBlur(src, out, cv::Size(), sigma, sigma, cv::BORDER_REFLECT);
    return out;
  }
  cv::Mat small, blurred, out;
  cv::resize(src, small, cv::Size(), 1.0 / factor, 1.0 / factor, cv::INTER_AREA);
  cv::GaussianBlur(small, blurred, cv::Size(), sigma / factor, sigma / factor, cv::BORDER_REFLECT);
  cv::resize(blurred, out, src.size(), 0, 0, cv::INTER_LINEAR);
  return out;
}

}  // namespace

void MsrcrOptions::Check() const {
  ProblemList p("MSRCR options");
  p.Require(!sigmas.empty(), "needs at least one scale");
  for (double s : sigmas) p.Require(s > 0, "scales must be > 0");
  p.Require(alpha > 0, "alpha must be > 0");
  p.Require(low_clip >= 0 && high_clip >= 0 && low_clip + high_clip < 1, "clip fractions must be >= 0 and sum < 1");
  p.ThrowIfAny();
}

cv::Mat Msrcr(const cv::Mat& image, const MsrcrOptions& o) {
  o.Check();
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
    throw InputError("MSRCR input", "needs an 8-bit grey or BGR image");
  cv::Mat f;
  image.convertTo(f, CV_32F, 1.0, 1.0);  // +1 keeps log finite
  std::vector<cv::Mat> ch;
  cv::split(f, ch);
  cv::Mat sum = cv::Mat::zeros(f.size(), CV_32F);
  for (const auto& c : ch) sum += c;
  cv::Mat log_sum;
  cv::log(sum, log_sum);
  const float w = 1.f / static_cast<float>(o.sigmas.size());
  std::vector<cv::Mat> out_ch;
  for (const auto& c : ch) {
    cv::Mat log_i;
    cv::log(c, log_i);
    cv::Mat r = cv::Mat::zeros(f.size(), CV_32F);
    for (double s : o.sigmas) {
      cv::Mat log_g;
      cv::log(LargeBlur(c, s), log_g);
      r += w * (log_i - log_g);
    }
    if (ch.size() == 3) {
      cv::Mat color = o.beta * (log_i + std::log(o.alpha) - log_sum);
      r = r.mul(color);
    }
    out_ch.push_back(r);
  }
  cv::Mat merged;
  cv::merge(out_ch, merged);
  // Histogram stretch over all channels together (keeps colour balance).
  cv::Mat flat = merged.reshape(1, 1).clone();
  std::vector<float> values(flat.begin<float>(), flat.end<float>());
  const size_t n = values.size();
  const size_t lo_k = std::min(n - 1, static_cast<size_t>(o.low_clip * n));
  const size_t hi_k = std::min(n - 1, static_cast<size_t>((1.0 - o.high_clip) * n));
  std::nth_element(values.begin(), values.begin() + lo_k, values.end());
  const float lo = values[lo_k];
  std::nth_element(values.begin(), values.begin() + hi_k, values.end());
  const float hi = values[hi_k];
  cv::Mat out;
  const double scale = hi > lo ? 255.0 / (hi - lo) : 1.0;
  merged.convertTo(out, CV_8U, scale, -lo * scale);
  return out;
}

}  // namespace vitrine::stereo
