#include "vitrine/synth/sequence.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "vitrine/core/enum_names.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/synth/random.h"

namespace vitrine::synth {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

double PolylineLength(const std::vector<Vector3d>& path) {
  double len = 0;
  for (std::size_t i = 1; i < path.size(); ++i) len += (path[i] - path[i - 1]).norm();
  return len;
}

// Point at arclength `s` (extrapolated along the end segments outside [0, length]).
Vector3d PointAt(const std::vector<Vector3d>& path, double s) {
  if (path.size() == 1) return path[0];
  if (s <= 0) return path[0] + (path[1] - path[0]).normalized() * s;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const double seg = (path[i] - path[i - 1]).norm();
    if (s <= seg || i + 1 == path.size()) return path[i - 1] + (path[i] - path[i - 1]) / seg * s;
    s -= seg;
  }
  return path.back();
}

// Smooth pseudo-random signal in about [-1, 1]: a sum of three seeded sines.
struct Wobble {
  double freq[3], phase[3];
  Wobble(Rng& rng, double f_lo, double f_hi) {
    for (int i = 0; i < 3; ++i) {
      freq[i] = rng.Uniform(f_lo, f_hi);
      phase[i] = rng.Uniform(0, 2 * M_PI);
    }
  }
  double operator()(double t) const {
    double v = 0;
    for (int i = 0; i < 3; ++i) v += std::sin(2 * M_PI * freq[i] * t + phase[i]);
    return v / 2.0;
  }
};

Matrix3d FrameZ(const Vector3d& axis, const Vector3d& x_hint) {
  const Vector3d z = axis.normalized();
  Vector3d x = x_hint - x_hint.dot(z) * z;
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  return r;
}

std::string Stamp(double t) { return fmt::format("{:.6f}", t); }

}  // namespace

void SequenceOptions::Check() const {
  ProblemList problems("sequence options");
  problems.Require(frames >= 1 && frames <= 100000, fmt::format("--frames must be in [1, 100000], got {}", frames));
  problems.Require(std::isfinite(fps) && fps > 0, "--fps must be > 0");
  problems.Require(width >= 16 && width <= 16384, fmt::format("--width must be in [16, 16384], got {}", width));
  problems.Require(height >= 16 && height <= 16384, fmt::format("--height must be in [16, 16384], got {}", height));
  problems.Require(static_cast<std::int64_t>(width) * height <= kMaxSynthPixels,
                   fmt::format("--width x --height must be at most {} Mpixel, got {}x{}", kMaxSynthPixels >> 20, width, height));
  problems.Require(std::isfinite(focal) && focal > 0, "--focal must be > 0");
  problems.Require(!stereo || (std::isfinite(baseline) && baseline > 0), "--baseline must be > 0 for --stereo");
  problems.Require(std::isfinite(lighting_change) && lighting_change >= 0 && lighting_change < 1,
                   "--lighting-change must be in [0, 1)");
  problems.Require(std::isfinite(person_speed) && person_speed > 0, "person_speed must be > 0");
  problems.ThrowIfAny();
  render.Check();
}

namespace {
constexpr std::array<EnumName<TrajectoryKind>, 3> kTrajectoryNames{
    {{TrajectoryKind::kOrbit, "orbit"}, {TrajectoryKind::kWalk, "walk"}, {TrajectoryKind::kHandheld, "handheld"}}};
}  // namespace

TrajectoryKind ParseTrajectoryKind(const std::string& name) { return ParseEnum(kTrajectoryNames, name, "trajectory"); }
std::string ToString(TrajectoryKind kind) { return EnumToString(kTrajectoryNames, kind); }

PinholeCamera SequenceCamera(const SequenceOptions& o) {
  PinholeCamera c;
  c.width = o.width;
  c.height = o.height;
  c.fx = c.fy = o.focal;
  c.cx = (o.width - 1) / 2.0;
  c.cy = (o.height - 1) / 2.0;
  return c;
}

Trajectory MakeTrajectory(const Scene& scene, const SequenceOptions& o) {
  o.Check();
  Rng rng(o.seed ^ 0x7472616aULL);
  const double duration = std::max(1e-6, (o.frames - 1) / o.fps);
  Trajectory traj;
  traj.reserve(o.frames);
  const Wobble wx(rng, 0.3, 1.7), wy(rng, 0.3, 1.7), wz(rng, 0.3, 1.7);
  const Wobble rx(rng, 0.2, 1.5), ry(rng, 0.2, 1.5), rz(rng, 0.2, 1.5);
  const double theta0 = rng.Uniform(0, 2 * M_PI);
  const double path_len = PolylineLength(scene.walk_path);
  for (int i = 0; i < o.frames; ++i) {
    const double t = i / o.fps;
    StampedPose p;
    p.timestamp = t;
    if (o.trajectory == TrajectoryKind::kOrbit) {
      const double r = scene.orbit_radius;
      const double theta = theta0 + 0.45 / r * t;  // 0.45 m/s along the circle
      const Vector3d eye = scene.orbit_center + Vector3d(r * std::cos(theta), r * std::sin(theta), 0);
      const Vector3d eye_h(eye.x(), eye.y(), 1.5 + 0.1 * std::sin(0.5 * t));
      p.world_from_camera = LookAt(eye_h, scene.orbit_center + Vector3d(0, 0, 0.1 * std::sin(0.3 * t)));
    } else {
      const bool handheld = o.trajectory == TrajectoryKind::kHandheld;
      // Cover the path once over the sequence, at most at walking pace.
      const double speed = std::min(handheld ? 0.3 : 0.8, path_len / duration);
      const double s = speed * t;
      Vector3d eye = PointAt(scene.walk_path, s);
      eye.z() = 1.55 + (handheld ? 0.0 : 0.015 * std::sin(2 * M_PI * 1.8 * t));
      Vector3d ahead = PointAt(scene.walk_path, s + 1.5) - PointAt(scene.walk_path, s);
      ahead.z() = 0;
      const double sweep = 0.25 * std::sin(2 * M_PI * t / 5.0);
      ahead = Eigen::AngleAxisd(sweep, Vector3d::UnitZ()) * ahead.normalized();
      if (handheld) eye += 0.015 * Vector3d(wx(t), wy(t), wz(t));
      p.world_from_camera = LookAt(eye, eye + ahead - Vector3d(0, 0, 0.25));
      if (handheld) {
        const double a = 1.2 * M_PI / 180.0;
        const Matrix3d jitter = (Eigen::AngleAxisd(a * rx(t), Vector3d::UnitX()) * Eigen::AngleAxisd(a * ry(t), Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(a * rz(t), Vector3d::UnitZ()))
                                    .toRotationMatrix();
        p.world_from_camera.linear() = p.world_from_camera.linear() * jitter;
      }
    }
    traj.push_back(p);
  }
  return traj;
}

void AddWalkingPerson(Scene& scene, double time_s, double speed) {
  if (scene.person_path.size() < 2) return;
  const double len = PolylineLength(scene.person_path);
  double s = std::fmod(speed * time_s, 2 * len);
  const bool back = s > len;
  if (back) s = 2 * len - s;
  // Heading: along the path, reversed on the way back.
  Vector3d pos = PointAt(scene.person_path, s);
  Vector3d fwd = PointAt(scene.person_path, std::min(s + 0.01, len)) - PointAt(scene.person_path, std::max(s - 0.01, 0.0));
  fwd.z() = 0;
  fwd.normalize();
  if (back) fwd = -fwd;
  AddPerson(scene, pos, fwd, 2 * M_PI * speed * time_s / 1.4, kPersonObjectId);  // one gait cycle per 1.4 m
}

void AddPerson(Scene& scene, const Vector3d& pos, const Vector3d& heading, double gait_phase, int object_id) {
  Vector3d fwd(heading.x(), heading.y(), 0);
  fwd = fwd.norm() > 1e-9 ? fwd.normalized() : Vector3d::UnitX();
  const Vector3d up = Vector3d::UnitZ(), left = up.cross(fwd);
  Matrix3d body;
  body.col(0) = fwd;
  body.col(1) = left;
  body.col(2) = up;

  Material skin{Pattern::kNoise, {0.8, 0.6, 0.5}, {0.7, 0.5, 0.42}, 30, 1, 901};
  Material shirt{Pattern::kChecker, {0.75, 0.2, 0.15}, {0.9, 0.85, 0.8}, 12, 1, 902};
  Material trousers{Pattern::kNoise, {0.15, 0.2, 0.35}, {0.1, 0.12, 0.22}, 25, 1, 903};
  const int m_skin = scene.AddMaterial(skin), m_shirt = scene.AddMaterial(shirt), m_trousers = scene.AddMaterial(trousers);

  const double swing = 0.42 * std::sin(gait_phase);
  auto limb = [&](const Vector3d& joint, double angle, double length, double r_joint, double r_end, int mat) {
    const Vector3d down = body * Vector3d(std::sin(angle), 0, -std::cos(angle));
    Primitive p;
    p.shape = Shape::kFrustum;
    p.rotation = FrameZ(-down, fwd);  // local z from the far end up to the joint
    p.position = joint + down * (length / 2);
    p.size = {r_end, r_joint, length / 2};
    p.material = mat;
    p.object_id = object_id;
    scene.Add(p);
  };
  const Vector3d base(pos.x(), pos.y(), 0);
  limb(base + body * Vector3d(0, 0.1, 0.92), swing, 0.9, 0.075, 0.05, m_trousers);
  limb(base + body * Vector3d(0, -0.1, 0.92), -swing, 0.9, 0.075, 0.05, m_trousers);
  limb(base + body * Vector3d(0, 0.25, 1.46), -0.7 * swing, 0.62, 0.055, 0.04, m_shirt);
  limb(base + body * Vector3d(0, -0.25, 1.46), 0.7 * swing, 0.62, 0.055, 0.04, m_shirt);
  Primitive torso;
  torso.shape = Shape::kBox;
  torso.rotation = body;
  torso.position = base + Vector3d(0, 0, 1.2);
  torso.size = {0.11, 0.2, 0.29};
  torso.material = m_shirt;
  torso.object_id = object_id;
  scene.Add(torso);
  Primitive neck = torso;
  neck.shape = Shape::kFrustum;
  neck.position = base + Vector3d(0, 0, 1.53);
  neck.size = {0.055, 0.05, 0.05};
  neck.material = m_skin;
  scene.Add(neck);
  Primitive head = torso;
  head.shape = Shape::kSphere;
  head.position = base + Vector3d(0, 0, 1.68);
  head.size = Vector3d::Constant(0.11);
  head.material = m_skin;
  scene.Add(head);
}

SequenceFrame RenderSequenceFrame(const Scene& scene, const SequenceOptions& o, const StampedPose& pose, int index) {
  SequenceFrame f;
  f.timestamp = pose.timestamp;
  f.world_from_camera = pose.world_from_camera;
  Scene at_time = scene;
  if (o.person) AddWalkingPerson(at_time, pose.timestamp, o.person_speed);
  RenderOptions ro = o.render;
  ro.light_scale *= 1.0 + o.lighting_change * std::sin(2 * M_PI * pose.timestamp / 4.0);
  ro.noise_seed = SplitMix64(o.render.noise_seed + 0x1000ULL * static_cast<std::uint64_t>(index));
  const PinholeCamera cam = SequenceCamera(o);
  RenderedView left = RenderView(at_time, cam, pose.world_from_camera, ro);
  f.rgb = left.color;
  f.depth = left.depth;
  if (o.person) f.mask = left.object_id == kPersonObjectId;  // 255 / 0
  if (o.stereo) {
    ro.noise_seed = SplitMix64(ro.noise_seed ^ 0x7269676874ULL);
    f.right = RenderView(at_time, cam, pose.world_from_camera * Eigen::Translation3d(o.baseline, 0, 0), ro).color;
  }
  return f;
}

SequenceSummary WriteSequence(const fs::path& dir, const Scene& scene, const SequenceOptions& o) {
  o.Check();
  const Trajectory traj = MakeTrajectory(scene, o);
  EnsureDirectory(dir / "rgb");
  EnsureDirectory(dir / "depth");
  if (o.stereo) EnsureDirectory(dir / "right");
  if (o.person) EnsureDirectory(dir / "mask");
  std::string rgb_txt = "# color images (vitrine synth)\n# timestamp filename\n";
  std::string depth_txt = "# depth maps (vitrine synth): uint16 PNG, metres * 5000\n# timestamp filename\n";
  std::string right_txt = "# right images of the rectified stereo pair (vitrine synth)\n# timestamp filename\n";
  std::string mask_txt = "# person masks (vitrine synth): 255 = person\n# timestamp filename\n";
  std::string assoc;
  SequenceSummary summary;
  Progress progress("synth sequence", traj.size());
  for (std::size_t i = 0; i < traj.size(); ++i) {
    const SequenceFrame f = RenderSequenceFrame(scene, o, traj[i], static_cast<int>(i));
    const std::string t = Stamp(f.timestamp);
    WriteImage(dir / "rgb" / (t + ".png"), f.rgb);
    WriteDepthPng(dir / "depth" / (t + ".png"), f.depth);
    rgb_txt += fmt::format("{} rgb/{}.png\n", t, t);
    depth_txt += fmt::format("{} depth/{}.png\n", t, t);
    assoc += fmt::format("{} rgb/{}.png {} depth/{}.png\n", t, t, t, t);
    if (o.stereo) {
      WriteImage(dir / "right" / (t + ".png"), f.right);
      right_txt += fmt::format("{} right/{}.png\n", t, t);
    }
    if (o.person) {
      WriteImage(dir / "mask" / (t + ".png"), f.mask);
      mask_txt += fmt::format("{} mask/{}.png\n", t, t);
      summary.person_frames += cv::countNonZero(f.mask) > 0;
    }
    if (i > 0) summary.path_length_m += (traj[i].world_from_camera.translation() - traj[i - 1].world_from_camera.translation()).norm();
    progress.Advance();
  }
  progress.Finish();
  summary.frames = static_cast<int>(traj.size());
  WriteFileAtomically(dir / "rgb.txt", rgb_txt);
  WriteFileAtomically(dir / "depth.txt", depth_txt);
  WriteFileAtomically(dir / "associations.txt", assoc);
  if (o.stereo) WriteFileAtomically(dir / "right.txt", right_txt);
  if (o.person) WriteFileAtomically(dir / "mask.txt", mask_txt);
  WriteTumTrajectory(dir / "groundtruth.txt", traj);

  const PinholeCamera cam = SequenceCamera(o);
  nlohmann::ordered_json camera;
  camera["width"] = cam.width;
  camera["height"] = cam.height;
  camera["fx"] = cam.fx;
  camera["fy"] = cam.fy;
  camera["cx"] = cam.cx;
  camera["cy"] = cam.cy;
  camera["distortion"] = {0, 0, 0, 0, 0};
  camera["depth_scale"] = kTumDepthScale;
  camera["fps"] = o.fps;
  if (o.stereo) camera["baseline_m"] = o.baseline;
  WriteFileAtomically(dir / "camera.json", camera.dump(2) + "\n");
  if (o.stereo) {
    SaveStereoCalibration(dir / "calib.yaml",
                          StereoCalibration::Ideal(cv::Size(cam.width, cam.height), cam.fx, cam.cx, cam.cy, o.baseline));
  }
  nlohmann::ordered_json meta;
  meta["name"] = fmt::format("vitrine synth {} {}", scene.name, ToString(o.trajectory));
  meta["generator"] = "vitrine synth sequence (CPU ray caster, exact ground truth)";
  meta["scene"] = scene.name;
  meta["trajectory"] = ToString(o.trajectory);
  meta["frames"] = summary.frames;
  meta["fps"] = o.fps;
  meta["seed"] = o.seed;
  meta["person"] = o.person;
  meta["stereo"] = o.stereo;
  meta["lighting_change"] = o.lighting_change;
  meta["supersample"] = o.render.supersample;
  meta["path_length_m"] = std::round(summary.path_length_m * 1000) / 1000;
  meta["person_frames"] = summary.person_frames;
  meta["format"] = {
      {"groundtruth.txt", "TUM 'timestamp tx ty tz qx qy qz qw': pose of the (left) camera in the world (world_from_camera), "
                          "OpenCV camera axes (x right, y down, z forward); world Z up, floor z = 0"},
      {"depth/*.png", "uint16, depth along the optical axis in metres = value / 5000, 0 = none"},
      {"right/*.png", "right view of a rectified pair: right camera = left camera moved by baseline_m along its x axis"},
      {"mask/*.png", "8-bit, 255 = pixel shows the walking person"},
      {"associations.txt", "'t_rgb rgb/x.png t_depth depth/x.png' (ORB-SLAM2 style); rgb and depth are synchronous"}};
  meta["intrinsics"] = "camera.json";
  if (o.stereo) meta["calibration"] = "calib.yaml";
  WriteFileAtomically(dir / "meta.json", meta.dump(2) + "\n");
  return summary;
}

}  // namespace vitrine::synth
