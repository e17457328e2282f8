#pragma once
// Camera sequences through synthetic scenes, written in TUM RGB-D layout:
//
//   rgb/<t>.png  depth/<t>.png (uint16, metres * 5000)  [right/<t>.png]  [mask/<t>.png]
//   rgb.txt depth.txt [right.txt] [mask.txt]   "timestamp filename" lists
//   associations.txt                             "t rgb/t.png t depth/t.png" (ORB-SLAM2 style)
//   groundtruth.txt                              TUM poses of the left/RGB camera (world_from_camera)
//   camera.json                                  intrinsics (+ baseline, depth scale)
//   [calib.yaml]                                 StereoCalibration::Ideal with --stereo
//   meta.json                                    what was generated and the conventions
//
// `t` is the timestamp frame / fps printed with 6 decimals. Depth and poses are exact, so a
// point seen in two frames reprojects with the GT poses to the right pixel.
#include <opencv2/core.hpp>
#include <string>

#include "vitrine/core/camera.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/synth/render.h"
#include "vitrine/synth/scene.h"

namespace vitrine::synth {

enum class TrajectoryKind {
  kOrbit,     // circle around Scene::orbit_center, looking at it
  kWalk,      // along Scene::walk_path at walking pace, looking ahead with a slow head sweep
  kHandheld,  // slow walk with hand-held jitter (small smooth random shakes of position and rotation)
};

struct SequenceOptions {
  int frames = 60;
  double fps = 30;
  TrajectoryKind trajectory = TrajectoryKind::kOrbit;
  bool person = false;   // a walking person along Scene::person_path, with masks
  bool stereo = false;   // also render right images
  int width = 640;
  int height = 480;
  double focal = 525;     // pixels (fx = fy); principal point at the image centre
  double baseline = 0.1;  // metres, for stereo
  double lighting_change = 0;  // lights vary by +- this fraction (period 4 s)
  double person_speed = 1.2;   // m/s
  std::uint64_t seed = 1;      // trajectory jitter and phases
  RenderOptions render;
  void Check() const;  // throws OptionsError listing every problem
};

TrajectoryKind ParseTrajectoryKind(const std::string& name);  // orbit, walk, handheld
std::string ToString(TrajectoryKind kind);

PinholeCamera SequenceCamera(const SequenceOptions& options);

// Exact poses (world_from_camera, OpenCV camera axes) with timestamps frame / fps.
Trajectory MakeTrajectory(const Scene& scene, const SequenceOptions& options);

// Adds the walking person (object id kPersonObjectId) at time `time_s`: walks back and
// forth along scene.person_path at `speed`, legs and arms swinging.
void AddWalkingPerson(Scene& scene, double time_s, double speed);
// Adds a person (about 1.8 m tall) standing on the floor at `position` (z ignored), facing
// `heading` (horizontal part used), legs and arms at `gait_phase` (radians, 0: upright),
// all primitives labelled `object_id`.
void AddPerson(Scene& scene, const Eigen::Vector3d& position, const Eigen::Vector3d& heading, double gait_phase, int object_id);

struct SequenceFrame {
  double timestamp = 0;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  cv::Mat rgb;    // CV_8UC3 BGR
  cv::Mat depth;  // CV_32F metres (z), +inf = none
  cv::Mat right;  // CV_8UC3 BGR (stereo only)
  cv::Mat mask;   // CV_8U 255 = person (person only)
};

// Renders frame `index` at `pose` (scene without the person: it is added here when enabled).
SequenceFrame RenderSequenceFrame(const Scene& scene, const SequenceOptions& options, const StampedPose& pose, int index);

struct SequenceSummary {
  int frames = 0;
  double path_length_m = 0;
  int person_frames = 0;  // frames in which the person is visible
};

// Renders every frame (progress bar) and writes the layout above into `dir`.
SequenceSummary WriteSequence(const fs::path& dir, const Scene& scene, const SequenceOptions& options);

}  // namespace vitrine::synth
