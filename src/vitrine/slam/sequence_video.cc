// Side-by-side (or top/bottom) composite stereo video, recorded or live, with a Vitrine
// calibration YAML: each frame is split and rectified on the fly.
#include <fmt/format.h>

#include <cmath>

#include "vitrine/calib/composite.h"
#include "vitrine/calib/rectifier.h"
#include "vitrine/core/error.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/core/video_source.h"
#include "vitrine/slam/sequence_internal.h"

namespace vitrine::slam::detail {
namespace {

class CompositeSequence final : public Sequence {
 public:
  CompositeSequence(SequenceInfo info, std::unique_ptr<VideoSource> source, std::string source_name, const SequenceOptions& o,
                    std::unique_ptr<calib::Rectifier> rectifier, calib::StereoFrame first, TimedImage first_image)
      : info_(std::move(info)),
        source_(std::move(source)),
        source_name_(std::move(source_name)),
        composite_(o.composite),
        max_frames_(o.max_frames),
        rectifier_(std::move(rectifier)),
        first_(std::move(first)),
        first_image_(std::move(first_image)) {}

  const SequenceInfo& info() const override { return info_; }

  std::optional<InputFrame> Next() override {
    if (max_frames_ > 0 && delivered_ >= max_frames_) return std::nullopt;
    calib::StereoFrame views;
    TimedImage image;
    if (delivered_ == 0) {
      views = std::move(first_);
      image = std::move(first_image_);
    } else {
      std::optional<TimedImage> next = source_->Next();
      if (!next) return std::nullopt;
      image = std::move(*next);
      views = calib::SplitComposite(image.image, composite_, FrameName(image));
    }
    const calib::StereoFrame rectified = rectifier_->Rectify(views.left, views.right, FrameName(image));
    InputFrame out;
    out.index = delivered_++;
    // Strictly increasing even where the container repeats a position.
    out.timestamp = out.index == 0 ? image.time_s : std::max(image.time_s, last_time_ + 1e-6);
    last_time_ = out.timestamp;
    out.name = image.name;
    out.image = rectified.left;
    out.right = rectified.right;
    return out;
  }

 private:
  std::string FrameName(const TimedImage& image) const { return fmt::format("{} {}", source_name_, image.name); }

  SequenceInfo info_;
  std::unique_ptr<VideoSource> source_;
  std::string source_name_;
  calib::CompositeOptions composite_;
  int max_frames_ = 0;
  std::unique_ptr<calib::Rectifier> rectifier_;
  calib::StereoFrame first_;
  TimedImage first_image_;
  int delivered_ = 0;
  double last_time_ = 0;
};

}  // namespace

std::unique_ptr<Sequence> OpenComposite(const SequenceOptions& o) {
  const std::string calibration_name = o.calibration.string();
  StereoCalibration calib = LoadStereoCalibration(o.calibration);
  calib.Check(calibration_name);
  auto rectifier = std::make_unique<calib::Rectifier>(std::move(calib), /*alpha=*/0.0);
  const StereoCalibration& rect = rectifier->calibration();

  const std::string spec = o.path.string();
  const std::optional<int> camera = CameraIndexFromSpec(spec);
  std::unique_ptr<VideoSource> source = camera ? OpenCamera(*camera) : OpenVideoFile(o.path);
  for (int i = 0; i < o.first_frame; ++i) {
    if (!source->Next()) throw InputError(spec, fmt::format("has no frames after --first-frame {} ({} frames)", o.first_frame, i));
  }
  std::optional<TimedImage> first = source->Next();
  if (!first) throw InputError(spec, "no frame could be read");
  calib::StereoFrame views;
  try {
    views = calib::SplitComposite(first->image, o.composite, fmt::format("{} {}", spec, first->name));
  } catch (const InputError& e) {
    throw InputError(calibration_name, fmt::format("does not fit the video: {}", e.what()));
  }
  for (const cv::Mat* view : {&views.left, &views.right}) {
    if (view->size() != rect.image_size) {
      throw InputError(calibration_name,
                       fmt::format("is for {} views but the {} frames of {} split into {} and {}: the calibration does not fit the video",
                                   SizeText(rect.image_size.width, rect.image_size.height), SizeText(first->image.cols, first->image.rows),
                                   spec, SizeText(views.left.cols, views.left.rows), SizeText(views.right.cols, views.right.rows)));
    }
  }

  SequenceInfo info;
  info.kind = DatasetKind::kComposite;
  info.mode = SensorMode::kStereo;
  const cv::Mat_<double> P1(rect.P1), P2(rect.P2);
  info.camera = {P1(0, 0), P1(1, 1), P1(0, 2), P1(1, 2), rect.image_size.width, rect.image_size.height};
  info.baseline = -P2(0, 3) / P2(0, 0);
  if (!(info.baseline > 0)) {
    throw InputError(calibration_name, fmt::format("the right camera is not to the right of the left one (rectified baseline {:.4g}): "
                                                   "swapped views?", info.baseline));
  }
  info.rectified_from_camera = IsometryFromCv(rect.R1);
  info.frame_count = -1;
  info.description = fmt::format("composite stereo {} ({}), {} views, rectified, baseline {:.4f} m", spec, source->Describe(),
                                 SizeText(info.camera.width, info.camera.height), info.baseline);
  return std::make_unique<CompositeSequence>(std::move(info), std::move(source), spec, o, std::move(rectifier), std::move(views),
                                             std::move(*first));
}

}  // namespace vitrine::slam::detail
