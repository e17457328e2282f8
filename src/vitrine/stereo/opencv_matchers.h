#pragma once
// OpenCV's block matchers (StereoSGBM in SGBM and 3-way mode, StereoBM) behind
// Vitrine's disparity convention, so they can be compared with S-ELAS on the
// same footing: CV_32FC1 disparity of the LEFT image, +inf = no estimate, and
// d >= 0 means left (x, y) matches right (x - d, y).
// Defaults follow ../shared/data/stereo/BASELINES.md (grayscale input, block 5,
// P1 = 8*bs^2, P2 = 32*bs^2, uniqueness 10, speckle 100/32, disp12MaxDiff 1,
// preFilterCap 63: the values that reproduce that file's SGBM rows exactly).
#include <opencv2/core.hpp>
#include <string>

namespace vitrine::stereo {

// Grey value as cv::imread(path, IMREAD_GRAYSCALE) gives for a colour PNG (libpng's
// truncating BT.601 weights). cv::cvtColor rounds instead and differs by one level on
// about half the pixels, which moves SGBM's bad-x by up to 0.3 points: using the
// same grey as the baseline harness makes our SGBM rows reproduce BASELINES.md exactly.
// Input: 8-bit BGR or BGRA.
cv::Mat BgrToGrayLikeImread(const cv::Mat& bgr);

// numDisparities for OpenCV: max_disp (exclusive bound) rounded up to a multiple of 16.
int OpenCvNumDisparities(int max_disp);

struct SgbmOptions {
  enum class Mode { kSgbm, kThreeWay };
  Mode mode = Mode::kSgbm;
  int max_disp = 64;            // exclusive upper bound on disparity (rounded up to 16 for OpenCV)
  int block_size = 5;           // odd, >= 1
  int p1 = -1;                  // < 0: 8 * block_size^2
  int p2 = -1;                  // < 0: 32 * block_size^2 (must be > p1)
  int uniqueness_ratio = 10;    // percent
  int speckle_window = 100;     // 0 disables speckle filtering
  int speckle_range = 32;       // in disparity units (OpenCV multiplies by 16 internally)
  int disp12_max_diff = 1;      // < 0 disables the left/right check
  int pre_filter_cap = 63;      // as the BASELINES.md harness (0 would mean OpenCV's internal 15)

  int EffectiveP1() const { return p1 >= 0 ? p1 : 8 * block_size * block_size; }
  int EffectiveP2() const { return p2 >= 0 ? p2 : 32 * block_size * block_size; }
  void Check() const;
};

struct BmOptions {
  int max_disp = 64;            // exclusive upper bound on disparity (rounded up to 16 for OpenCV)
  int block_size = 9;           // odd, 5..255 (StereoBM's limits)
  int uniqueness_ratio = 10;
  int speckle_window = 100;
  int speckle_range = 32;
  int disp12_max_diff = 1;
  int texture_threshold = 10;   // StereoBM default: rejects flat windows
  int pre_filter_cap = 31;      // 1..63

  void Check() const;
};

// Both images: same size, 8-bit (1, 3 or 4 channels; colour is converted to grey)
// or 16-bit (scaled to 8 bits); colour goes through BgrToGrayLikeImread. Throws InputError for unusable input, OptionsError
// for bad options. Columns x < numDisparities - 1, where OpenCV has no full search
// range, are reported as +inf (OpenCV leaves them without estimate too).
cv::Mat ComputeSgbmDisparity(const cv::Mat& left, const cv::Mat& right, const SgbmOptions& options);
cv::Mat ComputeBmDisparity(const cv::Mat& left, const cv::Mat& right, const BmOptions& options);

// Converts OpenCV's fixed-point (CV_16S, 4 fractional bits) output to Vitrine's
// convention: values below min_disparity*16 (OpenCV's "invalid" is
// (min_disparity - 1) * 16) become +inf. `border` leading columns are set to +inf.
cv::Mat OpenCvDisparityToFloat(const cv::Mat& fixed_point, int min_disparity, int border);

}  // namespace vitrine::stereo
