#pragma once
// Image and disparity I/O with errors that name the file.
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <string>
#include <string_view>

#include "vitrine/core/file_util.h"

namespace vitrine {

// Largest image accepted from a file or a size field (calibration YAML, options): a side
// of 65536 and 256 Mpixel (a colour image of that size is 768 MB).
constexpr int kMaxImageSide = 1 << 16;
constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 28;

// cv::imread that throws InputError when the file is missing, not an image or corrupt,
// truncated (a JPEG without its end-of-image marker, a PNG without IEND: decoders only
// warn) or larger than kMaxImageSide / kMaxImagePixels.
cv::Mat ReadImage(const fs::path& path, int flags = -1 /* cv::IMREAD_UNCHANGED */);

// The checks ReadImage makes before decoding `data` (a file's bytes), for JPEG and PNG:
// throws InputError naming `name` for an empty, truncated or oversized image.
void CheckImageFile(const std::string& data, const std::string& name);

// cv::imwrite, atomically; throws InputError when the format cannot hold `image`.
void WriteImage(const fs::path& path, const cv::Mat& image);

// PFM (Portable Float Map): 1 channel "Pf" or 3 channels "PF", little-endian,
// rows stored bottom-to-top as the spec says. Returns CV_32FC1 / CV_32FC3.
cv::Mat ReadPfm(const fs::path& path);
// The same, from the file's bytes held in memory (`name` is used in error messages).
cv::Mat ParsePfm(std::string_view data, const std::string& name);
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
