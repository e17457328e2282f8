#include "vitrine/cloud/rgbd_frames.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine::cloud {
namespace {

bool IsImage(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".png" || ext == ".pfm" || ext == ".exr" || ext == ".tif" || ext == ".tiff" || ext == ".jpg" ||
         ext == ".jpeg";
}

std::vector<fs::path> ListImages(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir.string(), "not a directory");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file() && IsImage(e.path())) files.push_back(e.path());
  }
  if (files.empty()) throw InputError(dir.string(), "contains no images");
  std::sort(files.begin(), files.end(),
            [](const fs::path& a, const fs::path& b) { return NaturalLess(a.filename().string(), b.filename().string()); });
  return files;
}

std::optional<double> StemNumber(const fs::path& p) {
  const std::string s = p.stem().string();
  double v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

}  // namespace

void RgbdFrameOptions::Check() const {
  ProblemList problems("RGB-D frame options");
  problems.Require(max_color_gap >= 0, "max_color_gap must be >= 0");
  problems.Require(max_pose_gap >= 0, "max_pose_gap must be >= 0");
  problems.ThrowIfAny();
}

std::vector<RgbdFrame> ListRgbdFrames(const fs::path& depth_dir, const fs::path& color_dir,
                                      const Trajectory* trajectory, const RgbdFrameOptions& options) {
  options.Check();
  const std::vector<fs::path> depth = ListImages(depth_dir);
  std::vector<fs::path> color;
  if (!color_dir.empty()) color = ListImages(color_dir);
  std::vector<std::pair<double, fs::path>> color_times;
  bool color_numbered = !color.empty();
  for (const auto& c : color) {
    auto t = StemNumber(c);
    if (!t) color_numbered = false;
    color_times.emplace_back(t.value_or(0), c);
  }
  std::vector<RgbdFrame> frames;
  for (std::size_t i = 0; i < depth.size(); ++i) {
    RgbdFrame f;
    f.depth = depth[i];
    const auto t = StemNumber(depth[i]);
    f.timestamp = t.value_or(static_cast<double>(i));
    if (!color.empty()) {
      if (t && color_numbered) {
        double best = 1e300;
        for (const auto& [ct, path] : color_times) {
          if (std::abs(ct - *t) < best) {
            best = std::abs(ct - *t);
            f.color = path;
          }
        }
        if (best > options.max_color_gap) f.color.clear();
      } else if (color.size() == depth.size()) {
        f.color = color[i];
      } else {
        throw InputError(color_dir.string(), fmt::format("{} colour images for {} depth images and names are not "
                                                         "timestamps", color.size(), depth.size()));
      }
    }
    if (trajectory) {
      f.world_from_camera = PoseAt(*trajectory, f.timestamp, options.max_pose_gap);
      if (!f.world_from_camera) continue;  // no pose: cannot place it
    }
    frames.push_back(std::move(f));
  }
  if (frames.empty()) throw InputError(depth_dir.string(), "no frame has a pose in the trajectory");
  return frames;
}

cv::Mat ReadDepthFrame(const fs::path& path, double depth_png_scale) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (ext == ".pfm") return ReadPfm(path);
  if (ext == ".png") return ReadDepthPng(path, depth_png_scale);
  cv::Mat m = ReadImage(path);
  if (m.channels() != 1) throw InputError(path.string(), "depth image must have one channel");
  cv::Mat out;
  m.convertTo(out, CV_32F);
  return out;
}

}  // namespace vitrine::cloud
