#include "vitrine/stereo/opencv_matchers.h"

#include <fmt/format.h>

#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::stereo {
namespace {

constexpr float kInvalid = std::numeric_limits<float>::infinity();

// OpenCV's matchers want 8-bit single-channel images.
cv::Mat ToGray8(const cv::Mat& image, const char* which) {
  if (image.empty()) throw InputError(which, "image is empty");
  cv::Mat img = image;
  if (img.depth() == CV_16U) {
    img.convertTo(img, CV_8U, 1.0 / 257.0);
  } else if (img.depth() != CV_8U) {
    throw InputError(which, fmt::format("unsupported pixel depth {} (need 8- or 16-bit)", img.depth()));
  }
  if (img.channels() == 1) return img;
  if (img.channels() != 3 && img.channels() != 4) {
    throw InputError(which, fmt::format("unsupported channel count {}", img.channels()));
  }
  return BgrToGrayLikeImread(img);
}

void PrepareInputs(const cv::Mat& left, const cv::Mat& right, cv::Mat& gl, cv::Mat& gr) {
  gl = ToGray8(left, "left image");
  gr = ToGray8(right, "right image");
  if (gl.size() != gr.size()) {
    throw InputError("left/right images",
                     fmt::format("sizes differ: {}x{} vs {}x{}", gl.cols, gl.rows, gr.cols, gr.rows));
  }
}

cv::Mat AllInvalid(cv::Size size) { return cv::Mat(size, CV_32FC1, cv::Scalar(kInvalid)); }

}  // namespace

cv::Mat BgrToGrayLikeImread(const cv::Mat& bgr) {
  if (bgr.depth() != CV_8U || (bgr.channels() != 3 && bgr.channels() != 4)) {
    throw Error("BgrToGrayLikeImread: expects an 8-bit BGR or BGRA image");
  }
  // libpng's png_set_rgb_to_gray(0.299, 0.587) as OpenCV's PNG reader calls it:
  // 15-bit weights, truncated, grey pixels passed through unchanged.
  constexpr unsigned kR = 9797, kG = 19234, kB = 32768 - kR - kG;
  const int cn = bgr.channels();
  cv::Mat gray(bgr.size(), CV_8UC1);
  for (int r = 0; r < bgr.rows; ++r) {
    const uchar* src = bgr.ptr<uchar>(r);
    uchar* dst = gray.ptr<uchar>(r);
    for (int c = 0; c < bgr.cols; ++c, src += cn) {
      const unsigned b = src[0], g = src[1], red = src[2];
      dst[c] = (red == g && red == b) ? static_cast<uchar>(red) : static_cast<uchar>((kR * red + kG * g + kB * b) >> 15);
    }
  }
  return gray;
}

int OpenCvNumDisparities(int max_disp) { return std::max(16, (max_disp + 15) / 16 * 16); }

void SgbmOptions::Check() const {
  ProblemList problems("SGBM options");
  problems.Require(max_disp >= 1 && max_disp <= 4096, fmt::format("max_disp must be in [1, 4096], got {}", max_disp));
  problems.Require(block_size >= 1 && block_size % 2 == 1 && block_size <= 51,
                   fmt::format("block_size must be odd in [1, 51], got {}", block_size));
  problems.Require(EffectiveP1() >= 0, "p1 must be >= 0");
  problems.Require(EffectiveP2() > EffectiveP1(),
                   fmt::format("p2 ({}) must be greater than p1 ({})", EffectiveP2(), EffectiveP1()));
  problems.Require(uniqueness_ratio >= 0 && uniqueness_ratio <= 100, "uniqueness_ratio must be in [0, 100]");
  problems.Require(speckle_window >= 0, "speckle_window must be >= 0");
  problems.Require(speckle_range >= 0, "speckle_range must be >= 0");
  problems.Require(pre_filter_cap >= 0 && pre_filter_cap <= 63, "pre_filter_cap must be in [0, 63]");
  problems.ThrowIfAny();
}

void BmOptions::Check() const {
  ProblemList problems("StereoBM options");
  problems.Require(max_disp >= 1 && max_disp <= 4096, fmt::format("max_disp must be in [1, 4096], got {}", max_disp));
  problems.Require(block_size >= 5 && block_size <= 255 && block_size % 2 == 1,
                   fmt::format("block_size must be odd in [5, 255], got {}", block_size));
  problems.Require(uniqueness_ratio >= 0 && uniqueness_ratio <= 100, "uniqueness_ratio must be in [0, 100]");
  problems.Require(speckle_window >= 0, "speckle_window must be >= 0");
  problems.Require(speckle_range >= 0, "speckle_range must be >= 0");
  problems.Require(texture_threshold >= 0, "texture_threshold must be >= 0");
  problems.Require(pre_filter_cap >= 1 && pre_filter_cap <= 63, "pre_filter_cap must be in [1, 63]");
  problems.ThrowIfAny();
}

cv::Mat OpenCvDisparityToFloat(const cv::Mat& fixed_point, int min_disparity, int border) {
  if (fixed_point.type() != CV_16SC1) throw Error("OpenCvDisparityToFloat: expects CV_16SC1");
  const int lowest = min_disparity * cv::StereoMatcher::DISP_SCALE;
  constexpr float kScale = 1.0f / static_cast<float>(cv::StereoMatcher::DISP_SCALE);
  cv::Mat out(fixed_point.size(), CV_32FC1);
  const int border_cols = std::clamp(border, 0, fixed_point.cols);
  for (int r = 0; r < fixed_point.rows; ++r) {
    const auto* src = fixed_point.ptr<short>(r);
    auto* dst = out.ptr<float>(r);
    for (int c = 0; c < border_cols; ++c) dst[c] = kInvalid;
    for (int c = border_cols; c < fixed_point.cols; ++c) {
      dst[c] = src[c] < lowest ? kInvalid : static_cast<float>(src[c]) * kScale;
    }
  }
  return out;
}

cv::Mat ComputeSgbmDisparity(const cv::Mat& left, const cv::Mat& right, const SgbmOptions& options) {
  options.Check();
  cv::Mat gl, gr;
  PrepareInputs(left, right, gl, gr);
  const int num_disp = OpenCvNumDisparities(options.max_disp);
  // With no column that has the whole search range OpenCV has nothing to estimate.
  if (gl.cols <= num_disp) return AllInvalid(gl.size());
  const int mode = options.mode == SgbmOptions::Mode::kThreeWay ? cv::StereoSGBM::MODE_SGBM_3WAY
                                                                  : cv::StereoSGBM::MODE_SGBM;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      /*minDisparity=*/0, num_disp, options.block_size, options.EffectiveP1(), options.EffectiveP2(),
      options.disp12_max_diff, options.pre_filter_cap, options.uniqueness_ratio, options.speckle_window,
      options.speckle_range, mode);
  cv::Mat fixed;
  try {
    sgbm->compute(gl, gr, fixed);
  } catch (const cv::Exception& e) {
    throw Error(fmt::format("StereoSGBM failed: {}", e.what()));
  }
  // SGBM evaluates only x >= numDisparities (minDisparity 0); make sure the
  // strip it skips reads as "no estimate" whatever it holds.
  return OpenCvDisparityToFloat(fixed, 0, num_disp);
}

cv::Mat ComputeBmDisparity(const cv::Mat& left, const cv::Mat& right, const BmOptions& options) {
  options.Check();
  cv::Mat gl, gr;
  PrepareInputs(left, right, gl, gr);
  const int num_disp = OpenCvNumDisparities(options.max_disp);
  if (gl.cols <= num_disp + options.block_size || gl.rows <= options.block_size) return AllInvalid(gl.size());
  cv::Ptr<cv::StereoBM> bm = cv::StereoBM::create(num_disp, options.block_size);
  bm->setMinDisparity(0);
  bm->setUniquenessRatio(options.uniqueness_ratio);
  bm->setSpeckleWindowSize(options.speckle_window);
  bm->setSpeckleRange(options.speckle_range);
  bm->setDisp12MaxDiff(options.disp12_max_diff);
  bm->setTextureThreshold(options.texture_threshold);
  bm->setPreFilterCap(options.pre_filter_cap);
  cv::Mat fixed;
  try {
    bm->compute(gl, gr, fixed);
  } catch (const cv::Exception& e) {
    throw Error(fmt::format("StereoBM failed: {}", e.what()));
  }
  // StereoBM has no estimate left of numDisparities - 1 + block_size/2.
  return OpenCvDisparityToFloat(fixed, 0, num_disp - 1 + options.block_size / 2);
}

}  // namespace vitrine::stereo
