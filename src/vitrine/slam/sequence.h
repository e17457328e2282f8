#pragma once
// Input sequences for SLAM: TUM RGB-D folders, EuRoC MAV (mav0/), KITTI odometry,
// Vitrine's own `synth sequence` output (TUM layout + camera.json, right/ for stereo) and
// side-by-side composite video with a Vitrine calibration YAML (split + rectify on the fly).
//
// Every reader delivers frames in time order, rectified for stereo (left/right rows
// aligned, `SequenceInfo::camera` is the rectified left camera and `baseline` its
// baseline) and raw for RGB-D (the RGB image as recorded, depth registered to it,
// `distortion` holding the RGB camera's coefficients: SLAM undistorts keypoints, not
// images). Frames listed but absent on disk are skipped with one warning giving the count;
// an unreadable or wrong-sized image is an InputError naming the file.
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vitrine/calib/composite.h"
#include "vitrine/core/camera.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/trajectory_io.h"

namespace vitrine::slam {

enum class SensorMode { kRgbd, kStereo };
enum class DatasetKind { kTum, kEuroc, kKitti, kSynth, kComposite };

SensorMode ParseSensorMode(const std::string& name);    // "rgbd", "stereo"; OptionsError naming --mode
DatasetKind ParseDatasetKind(const std::string& name);  // "tum", "euroc", "kitti", "synth", "composite"
std::string ToString(SensorMode mode);
std::string ToString(DatasetKind kind);

struct InputFrame {
  int index = 0;          // 0-based among the frames delivered
  double timestamp = 0;   // seconds, increasing
  std::string name;       // file name (or "frame 12" for video), for messages
  cv::Mat image;          // left / RGB image, CV_8UC3 BGR or CV_8UC1 grey
  cv::Mat right;          // stereo: rectified right image, same size and type as `image`
  cv::Mat depth;          // RGB-D: CV_32F metres, 0 = no measurement, same size as `image`
  cv::Mat mask;           // optional CV_8U, 0 = ignore (a person), 255 = static scene (synth with a person)
};

struct SequenceInfo {
  DatasetKind kind = DatasetKind::kTum;
  SensorMode mode = SensorMode::kRgbd;
  PinholeCamera camera;             // rectified left (stereo) or RGB (RGB-D) camera, with image size
  std::vector<double> distortion;   // RGB-D only: k1 k2 p1 p2 [k3] of the raw RGB image (empty = none)
  double baseline = 0;              // stereo: metres (> 0)
  // Stereo readers that rectify (EuRoC, composite): the original left camera w.r.t. the
  // rectified one, so poses can be reported for the original camera. Identity otherwise.
  Eigen::Isometry3d rectified_from_camera = Eigen::Isometry3d::Identity();
  std::optional<Trajectory> ground_truth;  // world_from_camera of the (original) left/RGB camera
  int frame_count = 0;              // frames that will be delivered (after skipping missing ones); -1 = unknown (video)
  bool kitti_times_implicit = false;  // KITTI without times.txt: frame i at i * 0.1 s
  int missing_frames = 0;           // frames listed but absent on disk (skipped, one warning)
  std::string description;          // one line: "TUM RGB-D rgbd_dataset_freiburg1_rpy, 120 frames, 640x480"
};

struct SequenceOptions {
  DatasetKind kind = DatasetKind::kTum;
  SensorMode mode = SensorMode::kRgbd;  // KITTI and EuRoC: stereo only; TUM: rgbd only; synth/composite: either (composite: stereo)
  fs::path path;                        // dataset folder (composite: the video file, or camera / camera:N for a live camera)
  fs::path associations;                // TUM: optional "t rgb t depth" file (else rgb.txt + depth.txt within max_association_dt);
                                        // a relative path not found as given is looked up in the dataset folder
  fs::path calibration;                 // composite: Vitrine calibration YAML (required); TUM: optional (else --intrinsics / meta)
  std::vector<double> intrinsics;       // TUM: fx,fy,cx,cy[,k1,k2,p1,p2[,k3]] (from --intrinsics)
  double depth_scale = 5000;            // TUM/synth PNG depth: metres = value / depth_scale
  double max_association_dt = 0.02;     // seconds
  int first_frame = 0;                  // skip this many frames
  int max_frames = 0;                   // 0 = all
  calib::CompositeOptions composite;    // composite: how the two views share a frame (default side by side, left first)
  void Check() const;                   // OptionsError naming the flags (--dataset, --associations, ...)
};

class Sequence {
 public:
  virtual ~Sequence() = default;
  virtual const SequenceInfo& info() const = 0;
  // The next frame, or nullopt at the end. Throws InputError naming the file for an
  // unreadable image, a depth image of the wrong type or an image whose size does not fit
  // the calibration.
  virtual std::optional<InputFrame> Next() = 0;
};

// Opens the sequence: reads lists, calibration and ground truth (not the images). Throws
// InputError naming the file for malformed lists (also timestamps out of order), a missing
// calibration, a calibration that does not fit the images, or no frames at all.
std::unique_ptr<Sequence> OpenSequence(const SequenceOptions& options);

// A sequence whose frames come from `next` (nullopt ends it), e.g. frames rendered in memory.
std::unique_ptr<Sequence> MakeSequence(SequenceInfo info, std::function<std::optional<InputFrame>()> next);

}  // namespace vitrine::slam
