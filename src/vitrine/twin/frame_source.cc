#include "vitrine/twin/frame_source.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/detect/detect_run.h"

namespace vitrine::twin {
namespace {

cv::Mat ToBgr(const cv::Mat& m, const std::string& what) {
  if (m.empty()) throw InputError(what, "empty frame");
  if (m.depth() != CV_8U) throw InputError(what, "frame is not 8-bit");
  if (m.channels() == 3) return m;
  cv::Mat out;
  if (m.channels() == 1) cv::cvtColor(m, out, cv::COLOR_GRAY2BGR);
  else if (m.channels() == 4) cv::cvtColor(m, out, cv::COLOR_BGRA2BGR);
  else throw InputError(what, fmt::format("frame has {} channels", m.channels()));
  return out;
}

class CaptureSource final : public FrameSource {
 public:
  CaptureSource(cv::VideoCapture cap, std::string name, bool live, const VideoSourceOptions& o)
      : cap_(std::move(cap)), name_(std::move(name)), live_(live), options_(o), start_(std::chrono::steady_clock::now()) {
    fps_ = o.fps > 0 ? o.fps : cap_.get(cv::CAP_PROP_FPS);
    if (!(fps_ > 0 && fps_ < 1000)) fps_ = 30;
  }
  std::optional<Frame> Next() override {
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
      Frame f;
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

class ImageListSource final : public FrameSource {
 public:
  ImageListSource(std::vector<std::filesystem::path> files, const VideoSourceOptions& o) : files_(std::move(files)), options_(o) {
    if (files_.empty()) throw InputError("image source", "no image files");
  }
  std::optional<Frame> Next() override {
    if (next_ >= files_.size() || (options_.max_frames > 0 && emitted_ >= options_.max_frames)) return std::nullopt;
    const std::size_t i = next_;
    next_ += options_.stride;
    Frame f;
    f.index = static_cast<int>(i);
    f.name = files_[i].filename().string();
    f.image = ToBgr(ReadImage(files_[i], 1), files_[i].string());
    f.time_s = i / (options_.fps > 0 ? options_.fps : 1.0);
    emitted_++;
    return f;
  }
  std::string Describe() const override { return fmt::format("{} image(s)", files_.size()); }

 private:
  std::vector<std::filesystem::path> files_;
  VideoSourceOptions options_;
  std::size_t next_ = 0;
  int emitted_ = 0;
};

class SyntheticOfficeSource final : public FrameSource {
 public:
  explicit SyntheticOfficeSource(const SyntheticOfficeOptions& o) : options_(o), world_(o.world), renderer_(world_.RoomSize(), o.camera) {}
  std::optional<Frame> Next() override {
    const double t = index_ * options_.frame_interval_s;
    if (t > options_.duration_s + 1e-9) return std::nullopt;
    world_.StepTo(t);
    Frame f;
    f.index = index_;
    f.time_s = t;
    f.name = fmt::format("t={:.0f}s", t);
    f.world = world_.Items();
    OfficeFrame rendered = renderer_.Render(f.world, options_.world.seed * 1000003ULL + static_cast<std::uint64_t>(index_));
    f.image = std::move(rendered.image);
    f.truth = std::move(rendered.boxes);
    index_++;
    return f;
  }
  std::string Describe() const override {
    return fmt::format("synthetic office ({} desks, {} people, {:g} s every {:g} s, {}x{})", options_.world.desks, options_.world.people,
                       options_.duration_s, options_.frame_interval_s, options_.camera.width, options_.camera.height);
  }
  const pose::PlaneCamera* floor_camera() const override { return &renderer_.floor_camera(); }
  bool has_truth() const override { return true; }

 private:
  SyntheticOfficeOptions options_;
  OfficeWorld world_;
  OfficeRenderer renderer_;
  int index_ = 0;
};

void CheckVideoOptions(const VideoSourceOptions& o) {
  ProblemList p("frame source options");
  p.Require(o.fps >= 0 && o.fps < 1000, "--fps must be in [0, 1000)");
  p.Require(o.stride >= 1, "--stride must be >= 1");
  p.Require(o.max_frames >= 0, "--max-frames must be >= 0");
  p.ThrowIfAny();
}

}  // namespace

void SyntheticOfficeOptions::Check() const {
  world.Check();
  camera.Check();
  ProblemList p("synthetic office options");
  p.Require(std::isfinite(duration_s) && duration_s >= 0, "--duration must be >= 0");
  p.Require(std::isfinite(frame_interval_s) && frame_interval_s > 0, "--frame-interval must be > 0");
  p.Require(duration_s / frame_interval_s <= 1e6, "--duration / --frame-interval: at most a million frames");
  p.ThrowIfAny();
}

std::unique_ptr<FrameSource> OpenVideoSource(const std::filesystem::path& path, const VideoSourceOptions& o) {
  CheckVideoOptions(o);
  if (!std::filesystem::is_regular_file(path)) throw InputError(path.string(), "video file not found");
  cv::VideoCapture cap(path.string());
  if (!cap.isOpened()) throw InputError(path.string(), "cannot open the video (unknown container or codec)");
  return std::make_unique<CaptureSource>(std::move(cap), path.string(), false, o);
}

std::unique_ptr<FrameSource> OpenCameraSource(int index, const VideoSourceOptions& o) {
  CheckVideoOptions(o);
  cv::VideoCapture cap(index);
  if (!cap.isOpened()) throw InputError(fmt::format("camera {}", index), "cannot open the camera");
  return std::make_unique<CaptureSource>(std::move(cap), fmt::format("camera {}", index), true, o);
}

std::unique_ptr<FrameSource> OpenImageSource(const std::vector<std::filesystem::path>& files, const VideoSourceOptions& o) {
  CheckVideoOptions(o);
  return std::make_unique<ImageListSource>(files, o);
}

std::unique_ptr<FrameSource> OpenSyntheticOffice(const SyntheticOfficeOptions& o) {
  o.Check();
  return std::make_unique<SyntheticOfficeSource>(o);
}

std::unique_ptr<FrameSource> OpenFrameSource(const std::string& spec, const VideoSourceOptions& video, const SyntheticOfficeOptions& synth) {
  if (spec == "synth" || spec == "SYNTH") return OpenSyntheticOffice(synth);
  if (spec == "camera" || spec == "CAMERA") return OpenCameraSource(0, video);
  if (spec.rfind("camera:", 0) == 0) {
    try {
      std::size_t used = 0;
      const int index = std::stoi(spec.substr(7), &used);
      if (used == spec.size() - 7 && index >= 0) return OpenCameraSource(index, video);
    } catch (const std::exception&) {
    }
    throw InputError(spec, "camera source must be camera:N with N >= 0");
  }
  const std::filesystem::path path(spec);
  if (detect::IsVideoFile(path)) return OpenVideoSource(path, video);
  if (std::filesystem::is_directory(path)) {
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(path)) {
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp") files.push_back(e.path());
    }
    std::sort(files.begin(), files.end(), [](const auto& a, const auto& b) { return NaturalLess(a.filename().string(), b.filename().string()); });
    if (files.empty()) throw InputError(spec, "folder holds no PNG/JPG/BMP images");
    return OpenImageSource(files, video);
  }
  return OpenImageSource(ExpandFileList({spec}), video);
}

}  // namespace vitrine::twin
