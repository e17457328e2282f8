#pragma once
// Post-processing of disparity maps (CV_32F, +inf = invalid): ELAS's small-segment
// removal, adaptive mean and median filters, and the S-ELAS edge-preserving smoothing.
#include <opencv2/core.hpp>

namespace vitrine::stereo {

// Invalidates 4-connected segments (neighbours within `similarity` px) smaller than
// `min_size` pixels. Returns the number of pixels invalidated.
int RemoveSmallSegments(cv::Mat1f& disparity, int min_size, float similarity);

// Left/right consistency: a left pixel survives when the right map at x - d agrees
// within `threshold` px (and vice versa for the right map). Returns invalidated count.
int LeftRightCheck(cv::Mat1f& left, cv::Mat1f& right, float threshold);

// Edge-aware mean: separable horizontal then vertical weighted means over valid
// neighbours within `radius`, weights exp(-|I_p - I_q| / sigma_intensity), restricted
// to neighbours within `max_diff` px of the centre disparity. Invalid pixels stay invalid.
void AdaptiveMeanFilter(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma_intensity, float max_diff,
                        int threads = 1);

// Median of the valid pixels in a (2r+1)^2 window, for valid pixels only.
void MedianFilterValid(cv::Mat1f& disparity, int radius, int threads = 1);

// Edge-preserving smoothing: weighted median guided by the grey image (weights from
// colour similarity), over valid pixels only; invalid pixels stay invalid. Windows whose
// disparities span less than 1 px are left as they are.
void EdgePreservingSmooth(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma, int threads = 1);

}  // namespace vitrine::stereo
