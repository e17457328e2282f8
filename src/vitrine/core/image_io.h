#pragma once
// Image and disparity I/O with errors that name the file.
#include <opencv2/core.hpp>

#include "vitrine/core/file_util.h"

namespace vitrine {

// cv::imread that throws InputError when the file is missing, not an image or corrupt.
cv::Mat ReadImage(const fs::path& path, int flags = -1 /* cv::IMREAD_UNCHANGED */);

// cv::imwrite, atomically; throws InputError when the format cannot hold `image`.
void WriteImage(const fs::path& path, const cv::Mat& image);

// PFM (Portable Float Map): 1 channel "Pf" or 3 channels "PF", little-endian,
// rows stored bottom-to-top as the spec says. Returns CV_32FC1 / CV_32FC3.
cv::Mat ReadPfm(const fs::path& path);
void WritePfm(const fs::path& path, const cv::Mat& image);

// Disparity maps are CV_32F pixels with +inf for "no estimate".
// .pfm stores floats; .png stores uint16 = round(d * 256), 0 = invalid (KITTI convention).
cv::Mat ReadDisparity(const fs::path& path, double png_scale = 256.0);
void WriteDisparity(const fs::path& path, const cv::Mat& disparity);

// Depth maps: CV_32F metres, 0 or non-finite = no depth. PNG uses TUM's uint16 = m * 5000.
constexpr double kTumDepthScale = 5000.0;
cv::Mat ReadDepthPng(const fs::path& path, double scale = kTumDepthScale);
void WriteDepthPng(const fs::path& path, const cv::Mat& depth_m, double scale = kTumDepthScale);

// Throws InputError naming `what` unless a and b have the same size.
void RequireSameSize(const cv::Mat& a, const cv::Mat& b, const std::string& what);

}  // namespace vitrine
