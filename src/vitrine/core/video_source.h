#pragma once
// Timed frames from a video file, a live camera or a list of image files: the frame-source
// part that `twin` (its detection loop) and `slam` (side-by-side composite stereo video) share.
// Every frame carries its time in seconds: the video position (index / fps when the container
// reports none or --fps overrides it), the steady clock since opening for a camera, and
// index / fps for image files.
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"

namespace vitrine {

struct TimedImage {
  cv::Mat image;      // CV_8UC3 BGR (grey and BGRA frames are converted)
  double time_s = 0;  // non-decreasing
  int index = 0;      // 0-based frame number in the source (counting the frames skipped by the stride)
  std::string name;   // file name, or "frame 12" for video and cameras
};

struct VideoSourceOptions {
  double fps = 0;      // 0: from the container (fallback 30); used when positions are missing. Image files: 0 -> 1
  int stride = 1;      // every n-th frame
  int max_frames = 0;  // 0: all
  void Check() const;  // OptionsError naming --fps, --stride, --max-frames
};

class VideoSource {
 public:
  virtual ~VideoSource() = default;
  // The next frame, or nullopt at the end. Throws InputError naming the source and the
  // frame for a frame that cannot be read (and for a source that never delivers one).
  virtual std::optional<TimedImage> Next() = 0;
  // "clip.mp4 (video, 25 fps)", "camera 0 (camera, 30 fps)", "12 image(s)".
  virtual std::string Describe() const = 0;
};

// Video file. Throws InputError naming the file when it is missing or cannot be opened.
std::unique_ptr<VideoSource> OpenVideoFile(const fs::path& path, const VideoSourceOptions& options = {});
// Live camera by index (time = seconds since opening, steady clock). InputError when it cannot be opened.
std::unique_ptr<VideoSource> OpenCamera(int index, const VideoSourceOptions& options = {});
// Image files in the given order (read as BGR); time = index / fps. InputError for an empty list.
std::unique_ptr<VideoSource> OpenImageFiles(std::vector<fs::path> files, const VideoSourceOptions& options = {});

// "camera" -> 0, "camera:N" -> N (also upper case); nullopt for anything else. Throws
// InputError naming `spec` for "camera:" followed by something that is not an index >= 0.
std::optional<int> CameraIndexFromSpec(const std::string& spec);

}  // namespace vitrine
