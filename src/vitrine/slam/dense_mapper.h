#pragma once
// The dense-mapping thread's work (seed A's point-cloud thread): keyframes (pose, colour,
// depth or a rectified pair) fused into cloud's bounded local/global voxel maps. Stereo
// keyframes get depth from S-ELAS (robotics preset); RGB-D depth is undistorted with the
// colour image. People masked in the input (and anything later seen through) stay out.
#include <Eigen/Geometry>
#include <memory>
#include <string>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/slam/map.h"
#include "vitrine/slam/sequence.h"

namespace vitrine::slam {

struct DenseMapperOptions {
  cloud::LocalGlobalMapOptions maps;
  std::string stereo_preset = "robotics";  // S-ELAS preset for stereo keyframes
  void Check() const;
};

struct DenseKeyframe {
  int id = -1;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  std::shared_ptr<const KeyframeImages> images;
};

struct DenseStats {
  int keyframes = 0;
  double seconds = 0;  // depth (S-ELAS) + fusion
  cloud::MapStats maps;
};

class DenseMapper {
 public:
  DenseMapper(const SequenceInfo& info, const DenseMapperOptions& options);
  ~DenseMapper();
  DenseMapper(const DenseMapper&) = delete;
  DenseMapper& operator=(const DenseMapper&) = delete;

  void Add(const DenseKeyframe& keyframe);
  // Depth (CV_32F metres, undistorted / rectified camera = camera()) and colour of a keyframe.
  void DepthOf(const KeyframeImages& images, cv::Mat& depth, cv::Mat& color, cv::Mat& mask);
  const cloud::LocalGlobalMap& maps() const;
  const PinholeCamera& camera() const;
  DenseStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine::slam
