#pragma once
// Post-processing of disparity maps (CV_32F, +inf = invalid): ELAS's small-segment
// removal, adaptive mean and median filters, and the S-ELAS edge-preserving smoothing.
#include <opencv2/core.hpp>

namespace vitrine::stereo {

// Invalidates 4-connected segments (neighbours within `similarity` px) smaller than
// `min_size` pixels. Returns the number of pixels invalidated. Stripes of rows are
// labelled in parallel and joined at their borders; the result is the same for any
// thread count.
int RemoveSmallSegments(cv::Mat1f& disparity, int min_size, float similarity, int threads = 1);

// Left/right consistency: a left pixel survives when the right map at x - d agrees
// within `threshold` px (and vice versa for the right map). Returns invalidated count.
// Rows in parallel.
int LeftRightCheck(cv::Mat1f& left, cv::Mat1f& right, float threshold, int threads = 1);

// Edge-aware mean: separable horizontal then vertical weighted means over valid
// neighbours within `radius`, weights exp(-|I_p - I_q| / sigma_intensity), restricted
// to neighbours within `max_diff` px of the centre disparity. Invalid pixels stay invalid.
void AdaptiveMeanFilter(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma_intensity, float max_diff,
                        int threads = 1);

// Median of the valid pixels in a (2r+1)^2 window, for valid pixels only (the
// (n/2)-th smallest of the n valid values; full 3x3 windows use a sorting network).
void MedianFilterValid(cv::Mat1f& disparity, int radius, int threads = 1);

// Edge-preserving smoothing: weighted median guided by the grey image (weights from
// colour similarity, in 16-bit fixed point so the result does not depend on summation
// order), over valid pixels only; invalid pixels stay invalid. Windows whose disparities
// span less than 1 px are left as they are.
void EdgePreservingSmooth(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma, int threads = 1);

}  // namespace vitrine::stereo
