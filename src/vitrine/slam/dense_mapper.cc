#include "vitrine/slam/dense_mapper.h"

#include <chrono>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/cloud/backproject.h"
#include "vitrine/stereo/s_elas.h"

namespace vitrine::slam {

void DenseMapperOptions::Check() const {
  maps.Check();
  (void)stereo::SElasPreset(stereo_preset);  // throws for an unknown preset
}

struct DenseMapper::Impl {
  SequenceInfo info;
  DenseMapperOptions options;
  cloud::LocalGlobalMap maps;
  std::unique_ptr<stereo::SElasMatcher> matcher;
  cv::Mat map_x, map_y;  // RGB-D undistortion
  DenseStats stats;
  Impl(const SequenceInfo& i, const DenseMapperOptions& o) : info(i), options(o), maps(o.maps) {
    if (info.mode == SensorMode::kStereo) matcher = std::make_unique<stereo::SElasMatcher>(stereo::SElasPreset(o.stereo_preset));
    if (info.mode == SensorMode::kRgbd && !info.distortion.empty()) {
      cv::initUndistortRectifyMap(cv::Mat(info.camera.K()), cv::Mat(info.distortion), cv::noArray(), cv::Mat(info.camera.K()),
                                  cv::Size(info.camera.width, info.camera.height), CV_32FC1, map_x, map_y);
    }
  }
};

DenseMapper::DenseMapper(const SequenceInfo& info, const DenseMapperOptions& options) {
  options.Check();
  impl_ = std::make_unique<Impl>(info, options);
}
DenseMapper::~DenseMapper() = default;
const cloud::LocalGlobalMap& DenseMapper::maps() const { return impl_->maps; }
const PinholeCamera& DenseMapper::camera() const { return impl_->info.camera; }

void DenseMapper::DepthOf(const KeyframeImages& images, cv::Mat& depth, cv::Mat& color, cv::Mat& mask) {
  Impl& s = *impl_;
  if (s.info.mode == SensorMode::kStereo) {
    const stereo::SElasResult result = s.matcher->Compute(images.color, images.right);
    depth = cloud::DisparityToDepth(result.left, s.info.camera.fx, s.info.baseline);
    color = images.color;
    mask = images.mask;
    return;
  }
  if (s.map_x.empty()) {
    depth = images.depth;
    color = images.color;
    mask = images.mask;
    return;
  }
  cv::remap(images.depth, depth, s.map_x, s.map_y, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  cv::remap(images.color, color, s.map_x, s.map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  if (!images.mask.empty()) cv::remap(images.mask, mask, s.map_x, s.map_y, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  else mask = cv::Mat();
}

void DenseMapper::Add(const DenseKeyframe& keyframe) {
  const auto start = std::chrono::steady_clock::now();
  cv::Mat depth, color, mask;
  DepthOf(*keyframe.images, depth, color, mask);
  cv::Mat bgr = color;
  if (color.type() == CV_8UC1) cv::cvtColor(color, bgr, cv::COLOR_GRAY2BGR);
  impl_->maps.AddFrame(depth, bgr, impl_->info.camera, keyframe.world_from_camera, mask);
  ++impl_->stats.keyframes;
  impl_->stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

DenseStats DenseMapper::stats() const {
  DenseStats s = impl_->stats;
  s.maps = impl_->maps.stats();
  return s;
}

}  // namespace vitrine::slam
