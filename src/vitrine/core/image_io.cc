#include "vitrine/core/image_io.h"

#include <fmt/format.h>

#include <bit>
#include <cstdint>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine {
namespace {

std::uint32_t Be16(const std::string& d, std::size_t at) {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(d[at])) << 8 | static_cast<unsigned char>(d[at + 1]);
}
std::uint32_t Be32(const std::string& d, std::size_t at) { return Be16(d, at) << 16 | Be16(d, at + 2); }

void RequirePlausibleSize(std::uint64_t width, std::uint64_t height, const std::string& name) {
  if (width > static_cast<std::uint64_t>(kMaxImageSide) || height > static_cast<std::uint64_t>(kMaxImageSide) ||
      width * height > static_cast<std::uint64_t>(kMaxImagePixels)) {
    throw InputError(name, fmt::format("image size {}x{} is beyond the limit ({} per side, {} Mpixel)", width, height,
                                       kMaxImageSide, kMaxImagePixels >> 20));
  }
}

// libjpeg only warns (and fills the rest grey) when a JPEG ends early: walk the
// markers (skipping each segment by its length, so an EXIF thumbnail's EOI does not
// count) and the entropy-coded data up to the end-of-image marker FF D9.
void CheckJpegStructure(const std::string& d, const std::string& name) {
  std::size_t pos = 2;
  const auto truncated = [&] {
    throw InputError(name, "truncated JPEG (the file ends before its end-of-image marker)");
  };
  while (true) {
    while (pos < d.size() && static_cast<unsigned char>(d[pos]) != 0xFF) ++pos;  // extraneous bytes (libjpeg skips them)
    while (pos < d.size() && static_cast<unsigned char>(d[pos]) == 0xFF) ++pos;  // fill bytes
    if (pos >= d.size()) truncated();
    const unsigned m = static_cast<unsigned char>(d[pos]);
    const std::size_t seg = pos + 1;  // the segment's length field
    if (m == 0xD9) return;  // EOI
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD7) || m == 0x00) {
      ++pos;
      continue;
    }
    if (seg + 2 > d.size()) truncated();
    const std::uint32_t len = Be16(d, seg);
    if (len < 2) throw InputError(name, fmt::format("corrupt JPEG (segment length {} at byte {})", len, seg));
    if (seg + len > d.size()) truncated();
    const bool sof = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
    if (sof && len >= 7) RequirePlausibleSize(Be16(d, seg + 5), Be16(d, seg + 3), name);
    pos = seg + len;
    if (m == 0xDA) {  // start of scan: entropy-coded data up to the next marker
      while (true) {
        if (pos + 1 >= d.size()) truncated();
        if (static_cast<unsigned char>(d[pos]) == 0xFF) {
          const unsigned n = static_cast<unsigned char>(d[pos + 1]);
          if (n == 0x00 || (n >= 0xD0 && n <= 0xD7)) {
            pos += 2;  // stuffed zero or restart marker
            continue;
          }
          if (n != 0xFF) break;  // a marker
        }
        ++pos;
      }
    }
  }
}

// libpng reports a short file as a read error, but check the chunk chain (and the
// size in IHDR before anything is allocated) the same way for every PNG.
void CheckPngStructure(const std::string& d, const std::string& name) {
  std::size_t pos = 8;
  while (true) {
    if (pos + 8 > d.size()) throw InputError(name, "truncated PNG (the file ends before its IEND chunk)");
    const std::uint64_t len = Be32(d, pos);
    const std::string type = d.substr(pos + 4, 4);
    if (len > 0x7FFFFFFFu) throw InputError(name, fmt::format("corrupt PNG (chunk length {} at byte {})", len, pos));
    if (pos + 12 + len > d.size()) throw InputError(name, "truncated PNG (the file ends inside a chunk)");
    if (type == "IHDR" && len >= 8) RequirePlausibleSize(Be32(d, pos + 8), Be32(d, pos + 12), name);
    if (type == "IEND") return;
    pos += 12 + len;
  }
}

}  // namespace

void CheckImageFile(const std::string& data, const std::string& name) {
  if (data.empty()) throw InputError(name, "empty file (not an image)");
  if (data.size() >= 3 && data.compare(0, 3, "\xFF\xD8\xFF") == 0) return CheckJpegStructure(data, name);
  if (data.size() >= 8 && data.compare(0, 8, "\x89PNG\r\n\x1A\n") == 0) return CheckPngStructure(data, name);
}

cv::Mat ReadImage(const fs::path& path, int flags) {
  CheckImageFile(ReadFile(path), path.string());
  cv::Mat image;
  try {
    image = cv::imread(path.string(), flags);
  } catch (const cv::Exception& e) {
    throw InputError(path.string(), fmt::format("cannot decode image ({})", e.what()));
  }
  if (image.empty()) throw InputError(path.string(), "not a readable image (unknown format or corrupt data)");
  return image;
}

void WriteImage(const fs::path& path, const cv::Mat& image) {
  if (image.empty()) throw InputError(path.string(), "refusing to write an empty image");
  WriteAtomically(path, [&](const fs::path& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp.string(), image);
    } catch (const cv::Exception& e) {
      throw InputError(path.string(), fmt::format("cannot encode image ({})", e.what()));
    }
    if (!ok) throw InputError(path.string(), "cannot write image (unsupported extension or depth)");
  });
}

cv::Mat ReadPfm(const fs::path& path) { return ParsePfm(ReadFile(path), path.string()); }

cv::Mat ParsePfm(std::string_view data, const std::string& name) {
  std::istringstream header{std::string(data)};
  std::string magic;
  int width = 0, height = 0;
  double scale = 0;
  header >> magic >> width >> height >> scale;
  if (!header || (magic != "Pf" && magic != "PF")) throw InputError(name, "not a PFM file (bad header)");
  if (width <= 0 || height <= 0 || width > 1 << 16 || height > 1 << 16) {
    throw InputError(name, fmt::format("PFM has implausible size {}x{}", width, height));
  }
  if (scale == 0 || !std::isfinite(scale)) throw InputError(name, "PFM scale must be non-zero");
  const std::streamoff end_of_header = header.tellg();  // -1 when the scale ends the file
  if (end_of_header < 0) throw InputError(name, "PFM truncated: no data after the header");
  const auto offset = static_cast<std::size_t>(end_of_header) + 1;  // one whitespace byte after the scale
  const int channels = magic == "PF" ? 3 : 1;
  const std::size_t bytes = static_cast<std::size_t>(width) * height * channels * sizeof(float);
  if (data.size() < offset + bytes) {
    throw InputError(name, fmt::format("PFM truncated: expected {} data bytes, found {}", bytes,
                                                data.size() > offset ? data.size() - offset : 0));
  }
  const bool little = scale < 0;
  const bool swap = little != (std::endian::native == std::endian::little);
  cv::Mat image(height, width, channels == 3 ? CV_32FC3 : CV_32FC1);
  const std::size_t row_bytes = static_cast<std::size_t>(width) * channels * sizeof(float);
  for (int r = 0; r < height; ++r) {
    // PFM rows go bottom to top.
    const char* src = data.data() + offset + static_cast<std::size_t>(height - 1 - r) * row_bytes;
    std::memcpy(image.ptr(r), src, row_bytes);
    if (swap) {
      auto* p = image.ptr<std::uint32_t>(r);
      for (std::size_t k = 0; k < static_cast<std::size_t>(width) * channels; ++k) p[k] = __builtin_bswap32(p[k]);
    }
  }
  if (channels == 3) cv::cvtColor(image, image, cv::COLOR_RGB2BGR);
  return image;
}

void WritePfm(const fs::path& path, const cv::Mat& image) {
  if (image.depth() != CV_32F || (image.channels() != 1 && image.channels() != 3)) {
    throw InputError(path.string(), "PFM needs a CV_32F image with 1 or 3 channels");
  }
  cv::Mat rgb = image;
  if (image.channels() == 3) cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
  std::string out = fmt::format("{}\n{} {}\n-1\n", image.channels() == 3 ? "PF" : "Pf", image.cols, image.rows);
  const std::size_t row_bytes = static_cast<std::size_t>(image.cols) * image.channels() * sizeof(float);
  const std::size_t head = out.size();
  out.resize(head + row_bytes * image.rows);
  static_assert(std::endian::native == std::endian::little, "PFM writer assumes a little-endian host");
  for (int r = 0; r < image.rows; ++r) {
    std::memcpy(out.data() + head + static_cast<std::size_t>(image.rows - 1 - r) * row_bytes, rgb.ptr(r), row_bytes);
  }
  WriteFileAtomically(path, out);
}

cv::Mat ReadDisparity(const fs::path& path, double png_scale) {
  const std::string ext = path.extension().string();
  if (ext == ".pfm" || ext == ".PFM") {
    cv::Mat d = ReadPfm(path);
    if (d.channels() != 1) throw InputError(path.string(), "disparity PFM must have one channel");
    return d;
  }
  cv::Mat raw = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (raw.channels() != 1) throw InputError(path.string(), "disparity PNG must have one channel");
  cv::Mat d;
  raw.convertTo(d, CV_32F, 1.0 / png_scale);
  d.setTo(std::numeric_limits<float>::infinity(), raw == 0);
  return d;
}

void WriteDisparity(const fs::path& path, const cv::Mat& disparity) {
  if (disparity.type() != CV_32FC1) throw InputError(path.string(), "disparity must be CV_32FC1");
  const std::string ext = path.extension().string();
  if (ext == ".pfm" || ext == ".PFM") return WritePfm(path, disparity);
  if (ext != ".png") throw InputError(path.string(), "disparity must be written as .pfm or .png");
  cv::Mat out(disparity.size(), CV_16UC1);
  for (int r = 0; r < disparity.rows; ++r) {
    const float* src = disparity.ptr<float>(r);
    auto* dst = out.ptr<std::uint16_t>(r);
    for (int c = 0; c < disparity.cols; ++c) {
      const float d = src[c];
      dst[c] = (std::isfinite(d) && d > 0) ? static_cast<std::uint16_t>(std::min(65535.0, std::round(d * 256.0))) : 0;
    }
  }
  WriteImage(path, out);
}

cv::Mat ReadDepthPng(const fs::path& path, double scale) {
  cv::Mat raw = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (raw.type() != CV_16UC1) throw InputError(path.string(), "depth PNG must be 16-bit single channel");
  cv::Mat depth;
  raw.convertTo(depth, CV_32F, 1.0 / scale);
  return depth;
}

void WriteDepthPng(const fs::path& path, const cv::Mat& depth_m, double scale) {
  if (depth_m.type() != CV_32FC1) throw InputError(path.string(), "depth must be CV_32FC1 metres");
  cv::Mat out(depth_m.size(), CV_16UC1);
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* src = depth_m.ptr<float>(r);
    auto* dst = out.ptr<std::uint16_t>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      const double v = src[c] * scale;
      dst[c] = (std::isfinite(v) && v > 0) ? static_cast<std::uint16_t>(std::min(65535.0, std::round(v))) : 0;
    }
  }
  WriteImage(path, out);
}

void RequireSameSize(const cv::Mat& a, const cv::Mat& b, const std::string& what) {
  if (a.size() != b.size()) {
    throw InputError(what, fmt::format("sizes differ: {}x{} vs {}x{}", a.cols, a.rows, b.cols, b.rows));
  }
}

}  // namespace vitrine
