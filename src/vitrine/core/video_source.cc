#include "vitrine/core/video_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine {
namespace {

cv::Mat ToBgr(const cv::Mat& m, const std::string& what) {
  if (m.empty()) throw InputError(what, "empty frame");
  if (m.depth() != CV_8U) throw InputError(what, "frame is not 8-bit");
  if (m.channels() == 3) return m;
  cv::Mat out;
  if (m.channels() == 1) {
    cv::cvtColor(m, out, cv::COLOR_GRAY2BGR);
  } else if (m.channels() == 4) {
    cv::cvtColor(m, out, cv::COLOR_BGRA2BGR);
  } else {
    throw InputError(what, fmt::format("frame has {} channels", m.channels()));
  }
  return out;
}

class CaptureSource final : public VideoSource {
 public:
  CaptureSource(cv::VideoCapture cap, std::string name, bool live, const VideoSourceOptions& o)
      : cap_(std::move(cap)), name_(std::move(name)), live_(live), options_(o), start_(std::chrono::steady_clock::now()) {
    fps_ = o.fps > 0 ? o.fps : cap_.get(cv::CAP_PROP_FPS);
    if (!(fps_ > 0 && fps_ < 1000)) fps_ = 30;
  }
  std::optional<TimedImage> Next() override {
    if (options_.max_frames > 0 && emitted_ >= options_.max_frames) return std::nullopt;
    cv::Mat image;
    while (true) {
      if (!cap_.read(image)) {
        // A live camera that has delivered frames before and stops is the end; one that
        // never delivered is an error (wrong index, busy device).
        if (read_ == 0) throw InputError(name_, "no frame could be read");
        return std::nullopt;
      }
      const int index = read_++;
      if (index % options_.stride != 0) continue;
      TimedImage f;
      f.index = index;
      f.name = fmt::format("frame {}", index);
      f.image = ToBgr(image, fmt::format("{} frame {}", name_, index)).clone();
      if (live_) {
        f.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
      } else {
        // Container timestamps (variable frame rate) unless --fps overrides them; a backend
        // that reports none gives 0 after the first frame, then index / fps is used.
        const double ms = options_.fps > 0 ? 0.0 : cap_.get(cv::CAP_PROP_POS_MSEC);
        f.time_s = ms > 0 ? ms / 1000.0 : index / fps_;
      }
      f.time_s = std::max(f.time_s, last_time_);  // never backwards
      last_time_ = f.time_s;
      emitted_++;
      return f;
    }
  }
  std::string Describe() const override { return fmt::format("{} ({}{:.3g} fps)", name_, live_ ? "camera, " : "video, ", fps_); }

 private:
  cv::VideoCapture cap_;
  std::string name_;
  bool live_;
  VideoSourceOptions options_;
  std::chrono::steady_clock::time_point start_;
  double fps_ = 30, last_time_ = 0;
  int read_ = 0, emitted_ = 0;
};

class ImageFileSource final : public VideoSource {
 public:
  ImageFileSource(std::vector<fs::path> files, const VideoSourceOptions& o) : files_(std::move(files)), options_(o) {
    if (files_.empty()) throw InputError("image source", "no image files");
  }
  std::optional<TimedImage> Next() override {
    if (next_ >= files_.size() || (options_.max_frames > 0 && emitted_ >= options_.max_frames)) return std::nullopt;
    const std::size_t i = next_;
    next_ += static_cast<std::size_t>(options_.stride);
    TimedImage f;
    f.index = static_cast<int>(i);
    f.name = files_[i].filename().string();
    f.image = ToBgr(ReadImage(files_[i], cv::IMREAD_COLOR), files_[i].string());
    f.time_s = static_cast<double>(i) / (options_.fps > 0 ? options_.fps : 1.0);
    emitted_++;
    return f;
  }
  std::string Describe() const override { return fmt::format("{} image(s)", files_.size()); }

 private:
  std::vector<fs::path> files_;
  VideoSourceOptions options_;
  std::size_t next_ = 0;
  int emitted_ = 0;
};

}  // namespace

void VideoSourceOptions::Check() const {
  ProblemList p("frame source options");
  p.Require(fps >= 0 && fps < 1000, "--fps must be in [0, 1000)");  // also refuses NaN
  p.Require(stride >= 1, "--stride must be >= 1");
  p.Require(max_frames >= 0, "--max-frames must be >= 0");
  p.ThrowIfAny();
}

std::unique_ptr<VideoSource> OpenVideoFile(const fs::path& path, const VideoSourceOptions& o) {
  o.Check();
  if (!fs::is_regular_file(path)) throw InputError(path.string(), "video file not found");
  cv::VideoCapture cap(path.string());
  if (!cap.isOpened()) throw InputError(path.string(), "cannot open the video (unknown container or codec)");
  return std::make_unique<CaptureSource>(std::move(cap), path.string(), false, o);
}

std::unique_ptr<VideoSource> OpenCamera(int index, const VideoSourceOptions& o) {
  o.Check();
  const std::string name = fmt::format("camera {}", index);
  if (index < 0) throw InputError(name, "camera index must be >= 0");
  cv::VideoCapture cap(index);
  if (!cap.isOpened()) throw InputError(name, "cannot open the camera");
  return std::make_unique<CaptureSource>(std::move(cap), name, true, o);
}

std::unique_ptr<VideoSource> OpenImageFiles(std::vector<fs::path> files, const VideoSourceOptions& o) {
  o.Check();
  return std::make_unique<ImageFileSource>(std::move(files), o);
}

std::optional<int> CameraIndexFromSpec(const std::string& spec) {
  if (spec == "camera" || spec == "CAMERA") return 0;
  if (spec.rfind("camera:", 0) != 0 && spec.rfind("CAMERA:", 0) != 0) return std::nullopt;
  const std::string number = spec.substr(7);
  const bool digits = !number.empty() && number.size() <= 6 &&
                      std::all_of(number.begin(), number.end(), [](unsigned char c) { return c >= '0' && c <= '9'; });
  if (!digits) throw InputError(spec, "camera source must be camera:N with N >= 0");
  return std::stoi(number);
}

}  // namespace vitrine
