// TUM RGB-D folders and Vitrine's `synth sequence` output (the TUM layout + camera.json).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/slam/sequence_internal.h"

namespace vitrine::slam::detail {
namespace {

void RequireFolder(const fs::path& dir, const std::string& what) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir.string(), fmt::format("not a folder (expected {})", what));
}

// k1 k2 p1 p2 [k3]; coefficients of richer models must be zero; all zero -> none.
std::vector<double> NormaliseDistortion(std::vector<double> d, const std::string& source) {
  for (std::size_t i = 5; i < d.size(); ++i) {
    if (d[i] != 0) {
      throw InputError(source, "distortion beyond k1 k2 p1 p2 k3 (rational or thin-prism model) is not supported for RGB-D");
    }
  }
  if (d.size() > 5) d.resize(5);
  if (std::all_of(d.begin(), d.end(), [](double v) { return v == 0; })) d.clear();
  return d;
}

// rgb.txt + depth.txt, associated by timestamp (TUM associate.py).
std::vector<FrameFiles> AssociateRgbDepth(const fs::path& dir, double max_dt) {
  const fs::path rgb_list = dir / "rgb.txt", depth_list = dir / "depth.txt";
  const std::vector<StampedFile> rgb = ReadStampedList(rgb_list);
  const std::vector<StampedFile> depth = ReadStampedList(depth_list);
  std::vector<double> ta, tb;
  for (const auto& e : rgb) ta.push_back(e.timestamp);
  for (const auto& e : depth) tb.push_back(e.timestamp);
  std::vector<FrameFiles> frames;
  for (const auto& [i, j] : AssociateByTime(ta, tb, max_dt)) {
    FrameFiles f;
    f.timestamp = rgb[i].timestamp;
    f.image = dir / rgb[i].file;
    f.depth = dir / depth[j].file;
    frames.push_back(std::move(f));
  }
  if (frames.empty()) {
    throw InputError(rgb_list.string(), fmt::format("no frame has a depth frame in {} within {:g} s", depth_list.string(), max_dt));
  }
  return frames;
}

std::vector<FrameFiles> FramesFromAssociations(const fs::path& dir, const fs::path& file) {
  std::vector<FrameFiles> frames;
  for (const auto& a : ReadAssociations(file)) {
    FrameFiles f;
    f.timestamp = a.first.timestamp;
    f.image = dir / a.first.file;
    f.depth = dir / a.second.file;
    frames.push_back(std::move(f));
  }
  return frames;
}

struct TumCamera {
  PinholeCamera camera;  // width/height 0 when the source has no size
  std::vector<double> distortion;
  std::string source;  // for messages
};

// The TUM Freiburg 1/2/3 calibrations (ORB-SLAM2's TUM1/2/3.yaml).
std::optional<TumCamera> TumDefaultCamera(const std::string& folder) {
  std::string name = folder;
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  auto has = [&](int n) {
    return name.find(fmt::format("freiburg{}", n)) != std::string::npos || name.find(fmt::format("fr{}", n)) != std::string::npos;
  };
  TumCamera c;
  if (has(1)) {
    c.camera = {517.306408, 516.469215, 318.643040, 255.313989, 640, 480};
    c.distortion = {0.262383, -0.953104, -0.005358, 0.002628, 1.163314};
  } else if (has(2)) {
    c.camera = {520.908620, 521.007327, 325.141442, 249.701764, 640, 480};
    c.distortion = {0.231222, -0.784899, -0.003257, -0.000105, 0.917205};
  } else if (has(3)) {
    c.camera = {535.4, 539.2, 320.1, 247.6, 640, 480};
  } else {
    return std::nullopt;
  }
  c.source = fmt::format("TUM default intrinsics for '{}' (give --intrinsics or --calib for other images)", folder);
  return c;
}

TumCamera CameraForTum(const SequenceOptions& o) {
  if (!o.intrinsics.empty()) {
    TumCamera c;
    c.camera.fx = o.intrinsics[0];
    c.camera.fy = o.intrinsics[1];
    c.camera.cx = o.intrinsics[2];
    c.camera.cy = o.intrinsics[3];
    c.distortion = NormaliseDistortion({o.intrinsics.begin() + 4, o.intrinsics.end()}, "--intrinsics");
    c.source = "--intrinsics";
    return c;
  }
  if (!o.calibration.empty()) {
    const StereoCalibration calib = LoadStereoCalibration(o.calibration);
    calib.Check(o.calibration.string());
    TumCamera c;
    c.camera = PinholeCamera::FromK(calib.K1, calib.image_size);
    std::vector<double> d;
    const cv::Mat_<double> D(calib.D1);
    for (int i = 0; i < static_cast<int>(D.total()); ++i) d.push_back(D(i));
    c.distortion = NormaliseDistortion(d, o.calibration.string());
    c.source = o.calibration.string();
    return c;
  }
  const std::string folder = FolderName(o.path);
  if (auto c = TumDefaultCamera(folder)) return *c;
  throw InputError(o.path.string(), fmt::format("the camera is unknown: the folder name '{}' names no TUM Freiburg camera "
                                                "(freiburg1/2/3, fr1/2/3); give --intrinsics fx,fy,cx,cy[,k1,k2,p1,p2,k3] or --calib",
                                                folder));
}

fs::path ResolveAssociations(const SequenceOptions& o) {
  const fs::path& a = o.associations;
  std::error_code ec;
  if (a.is_relative() && !fs::exists(a, ec) && fs::exists(o.path / a, ec)) return o.path / a;
  return a;
}

std::optional<Trajectory> ReadGroundTruthIfPresent(const fs::path& file) {
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  return ReadTumTrajectory(file, /*allow_repeated_timestamps=*/true);
}

std::string Describe(const std::string& what, const SequenceInfo& info) {
  std::string s = fmt::format("{}, {} frames, {}", what, info.frame_count, SizeText(info.camera.width, info.camera.height));
  if (info.mode == SensorMode::kStereo) s += fmt::format(", baseline {:.4f} m", info.baseline);
  if (info.missing_frames > 0) s += fmt::format(", {} listed frames missing", info.missing_frames);
  if (info.ground_truth) s += fmt::format(", ground truth ({} poses)", info.ground_truth->size());
  return s;
}

double JsonNumber(const nlohmann::json& j, const char* key, const fs::path& file, bool required, double fallback = 0) {
  if (!j.contains(key)) {
    if (required) throw InputError(file.string(), fmt::format("missing field '{}'", key));
    return fallback;
  }
  if (!j[key].is_number()) throw InputError(file.string(), fmt::format("field '{}' is not a number", key));
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) throw InputError(file.string(), fmt::format("field '{}' is not finite", key));
  return v;
}

}  // namespace

std::unique_ptr<Sequence> OpenTum(const SequenceOptions& o) {
  RequireFolder(o.path, "a TUM RGB-D sequence with rgb.txt and depth.txt");
  std::vector<FrameFiles> frames =
      o.associations.empty() ? AssociateRgbDepth(o.path, o.max_association_dt) : FramesFromAssociations(o.path, ResolveAssociations(o));
  SequenceInfo info;
  info.kind = DatasetKind::kTum;
  info.mode = SensorMode::kRgbd;
  const std::string name = FolderName(o.path);
  info.missing_frames = DropMissingFrames(frames, fmt::format("TUM RGB-D {}", o.path.string()));
  ApplyFrameWindow(frames, o, info.missing_frames);
  const TumCamera cam = CameraForTum(o);
  info.camera = cam.camera;
  info.distortion = cam.distortion;
  FitCameraToFirstFrame(info, frames.front(), cam.source);
  info.ground_truth = ReadGroundTruthIfPresent(o.path / "groundtruth.txt");
  info.frame_count = static_cast<int>(frames.size());
  info.description = Describe(fmt::format("TUM RGB-D {}", name), info);
  FileSequenceOptions fo;
  fo.depth_scale = o.depth_scale;
  return MakeFileSequence(std::move(info), std::move(frames), fo);
}

std::unique_ptr<Sequence> OpenSynth(const SequenceOptions& o) {
  RequireFolder(o.path, "a sequence written by `vitrine synth sequence`");
  const fs::path camera_file = o.path / "camera.json";
  RequireReadableFile(camera_file);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFile(camera_file));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(camera_file.string(), fmt::format("not valid JSON: {}", e.what()));
  }
  if (!j.is_object()) throw InputError(camera_file.string(), "expected a JSON object");
  SequenceInfo info;
  info.kind = DatasetKind::kSynth;
  info.mode = o.mode;
  info.camera.fx = JsonNumber(j, "fx", camera_file, true);
  info.camera.fy = JsonNumber(j, "fy", camera_file, true);
  info.camera.cx = JsonNumber(j, "cx", camera_file, true);
  info.camera.cy = JsonNumber(j, "cy", camera_file, true);
  const double width = JsonNumber(j, "width", camera_file, true), height = JsonNumber(j, "height", camera_file, true);
  if (!(info.camera.fx > 0 && info.camera.fy > 0) || !(width >= 1 && width <= kMaxImageSide && height >= 1 &&
                                                       height <= kMaxImageSide) ||
      width != std::floor(width) || height != std::floor(height)) {
    throw InputError(camera_file.string(), "needs positive fx, fy and a positive integer width and height");
  }
  info.camera.width = static_cast<int>(width);
  info.camera.height = static_cast<int>(height);
  // The depth scale the generator wrote (it knows how it encoded the PNGs).
  const double depth_scale = JsonNumber(j, "depth_scale", camera_file, false, o.depth_scale);
  if (!(depth_scale > 0)) throw InputError(camera_file.string(), "depth_scale must be > 0");

  std::vector<FrameFiles> frames;
  if (o.mode == SensorMode::kRgbd) {
    const fs::path assoc = o.path / "associations.txt";
    std::error_code ec;
    frames = fs::exists(assoc, ec) ? FramesFromAssociations(o.path, assoc) : AssociateRgbDepth(o.path, o.max_association_dt);
    std::vector<double> d;
    if (j.contains("distortion") && j["distortion"].is_array()) {
      for (const auto& v : j["distortion"]) {
        if (!v.is_number()) throw InputError(camera_file.string(), "field 'distortion' must hold numbers");
        d.push_back(v.get<double>());
      }
    }
    info.distortion = NormaliseDistortion(d, camera_file.string());
  } else {
    const fs::path right_list = o.path / "right.txt";
    std::error_code ec;
    if (!fs::exists(right_list, ec) || !fs::is_directory(o.path / "right", ec)) {
      throw InputError(right_list.string(), "--mode stereo needs right images (right.txt, right/): write the sequence with "
                                            "`vitrine synth sequence --stereo`");
    }
    info.baseline = JsonNumber(j, "baseline_m", camera_file, true);
    if (!(info.baseline > 0)) throw InputError(camera_file.string(), "baseline_m must be > 0");
    const std::vector<StampedFile> rgb = ReadStampedList(o.path / "rgb.txt");
    const std::vector<StampedFile> right = ReadStampedList(right_list);
    std::vector<double> ta, tb;
    for (const auto& e : rgb) ta.push_back(e.timestamp);
    for (const auto& e : right) tb.push_back(e.timestamp);
    for (const auto& [a, b] : AssociateByTime(ta, tb, o.max_association_dt)) {
      FrameFiles f;
      f.timestamp = rgb[a].timestamp;
      f.image = o.path / rgb[a].file;
      f.right = o.path / right[b].file;
      frames.push_back(std::move(f));
    }
    if (frames.empty()) throw InputError(right_list.string(), "no right image matches a left image in rgb.txt by timestamp");
  }
  // Person masks (255 = person in synth's files), matched by timestamp.
  const fs::path mask_list = o.path / "mask.txt";
  std::error_code ec;
  if (fs::exists(mask_list, ec)) {
    const std::vector<StampedFile> masks = ReadStampedList(mask_list);
    std::vector<double> ta, tb;
    for (const auto& f : frames) ta.push_back(f.timestamp);
    for (const auto& e : masks) tb.push_back(e.timestamp);
    for (const auto& [a, b] : AssociateByTime(ta, tb, o.max_association_dt)) frames[a].mask = o.path / masks[b].file;
  }
  info.missing_frames = DropMissingFrames(frames, fmt::format("synth sequence {}", o.path.string()));
  ApplyFrameWindow(frames, o, info.missing_frames);
  FitCameraToFirstFrame(info, frames.front(), camera_file.string());
  info.ground_truth = ReadGroundTruthIfPresent(o.path / "groundtruth.txt");
  info.frame_count = static_cast<int>(frames.size());
  info.description = Describe(fmt::format("synth {} {}", ToString(o.mode), FolderName(o.path)), info);
  FileSequenceOptions fo;
  fo.depth_scale = depth_scale;
  fo.mask_marks_person = true;
  return MakeFileSequence(std::move(info), std::move(frames), fo);
}

}  // namespace vitrine::slam::detail
