#pragma once
// Where the twin loop's frames come from: a video file, a live camera, a list of
// images, or the rendered synthetic office. Every frame carries its time in
// seconds (video position, wall clock for cameras, index / fps for images, the
// simulated clock for the synthetic office), which drives the mobility schedule.
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/video_source.h"
#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/twin/office_render.h"
#include "vitrine/twin/office_world.h"

namespace vitrine::twin {

struct Frame {
  cv::Mat image;      // BGR
  double time_s = 0;  // non-decreasing
  int index = 0;      // 0-based frame number
  std::string name;   // file name or "frame 12"
  // Synthetic office only: exact boxes and the world's state at this frame.
  std::vector<TruthBox> truth;
  std::vector<WorldItem> world;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame, or nullopt at the end. Throws InputError for a frame that cannot
  // be read (naming the source and the frame).
  virtual std::optional<Frame> Next() = 0;
  virtual std::string Describe() const = 0;
  // Camera w.r.t. the floor when the source knows it (synthetic office).
  virtual const pose::PlaneCamera* floor_camera() const { return nullptr; }
  // True when frames carry ground-truth boxes.
  virtual bool has_truth() const { return false; }
};

// Video files, cameras and image lists are read by core's VideoSource (shared with slam);
// these wrap it.
using VideoSourceOptions = vitrine::VideoSourceOptions;
// Video file. Throws InputError naming the file when it cannot be opened.
std::unique_ptr<FrameSource> OpenVideoSource(const std::filesystem::path& path, const VideoSourceOptions& options = {});
// Live camera by index (time = seconds since opening, steady clock).
std::unique_ptr<FrameSource> OpenCameraSource(int index, const VideoSourceOptions& options = {});
// Image files in the given order; time = index / fps (fps 0 -> 1).
std::unique_ptr<FrameSource> OpenImageSource(const std::vector<std::filesystem::path>& files, const VideoSourceOptions& options = {});

struct SyntheticOfficeOptions {
  OfficeWorldOptions world;
  OfficeCameraOptions camera;
  double duration_s = 1200;
  double frame_interval_s = 5;
  void Check() const;
};
std::unique_ptr<FrameSource> OpenSyntheticOffice(const SyntheticOfficeOptions& options);

// "synth" | "camera" | "camera:N" | a video file | an image folder or glob.
std::unique_ptr<FrameSource> OpenFrameSource(const std::string& spec, const VideoSourceOptions& video, const SyntheticOfficeOptions& synth);

}  // namespace vitrine::twin
