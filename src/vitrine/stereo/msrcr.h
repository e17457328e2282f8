#pragma once
// MSRCR: multi-scale retinex with colour restoration (Jobson, Rahman, Woodell 1997),
// used by S-ELAS to normalise illumination before matching.
//   R_i = sum_s w_s [log I_i - log(G_s * I_i)]            (multi-scale retinex)
//   C_i = beta [log(alpha I_i) - log(sum_c I_c)]           (colour restoration)
//   out = stretch(C_i * R_i) to 8 bit, clipping low_clip/high_clip of the histogram.
#include <vector>

#include <opencv2/core.hpp>

namespace vitrine::stereo {

struct MsrcrOptions {
  std::vector<double> sigmas{15, 80, 250};  // Gaussian surround scales in px (at full resolution)
  double alpha = 125;
  double beta = 46;
  double low_clip = 0.01;   // fraction of pixels clipped at the dark end
  double high_clip = 0.01;  // ... and at the bright end
  void Check() const;
};

// 8-bit grey or BGR in, same type out.
cv::Mat Msrcr(const cv::Mat& image, const MsrcrOptions& options = {});

}  // namespace vitrine::stereo
