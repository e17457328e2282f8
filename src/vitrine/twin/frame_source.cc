#include "vitrine/twin/frame_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/video_source.h"
#include "vitrine/detect/detect_run.h"

namespace vitrine::twin {
namespace {

// A core VideoSource (video file, camera, image files) as a twin FrameSource.
class VideoFrameSource final : public FrameSource {
 public:
  explicit VideoFrameSource(std::unique_ptr<VideoSource> source) : source_(std::move(source)) {}
  std::optional<Frame> Next() override {
    std::optional<TimedImage> t = source_->Next();
    if (!t) return std::nullopt;
    Frame f;
    f.image = std::move(t->image);
    f.time_s = t->time_s;
    f.index = t->index;
    f.name = std::move(t->name);
    return f;
  }
  std::string Describe() const override { return source_->Describe(); }

 private:
  std::unique_ptr<VideoSource> source_;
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
  return std::make_unique<VideoFrameSource>(OpenVideoFile(path, o));
}

std::unique_ptr<FrameSource> OpenCameraSource(int index, const VideoSourceOptions& o) {
  return std::make_unique<VideoFrameSource>(OpenCamera(index, o));
}

std::unique_ptr<FrameSource> OpenImageSource(const std::vector<std::filesystem::path>& files, const VideoSourceOptions& o) {
  return std::make_unique<VideoFrameSource>(OpenImageFiles(files, o));
}

std::unique_ptr<FrameSource> OpenSyntheticOffice(const SyntheticOfficeOptions& o) {
  o.Check();
  return std::make_unique<SyntheticOfficeSource>(o);
}

std::unique_ptr<FrameSource> OpenFrameSource(const std::string& spec, const VideoSourceOptions& video, const SyntheticOfficeOptions& synth) {
  if (spec == "synth" || spec == "SYNTH") return OpenSyntheticOffice(synth);
  if (const std::optional<int> camera = CameraIndexFromSpec(spec)) return OpenCameraSource(*camera, video);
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
