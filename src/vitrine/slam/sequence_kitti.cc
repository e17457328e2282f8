// KITTI odometry sequences: image_0/ (left) and image_1/ (right), rectified grey pairs,
// calib.txt (P0, P1), times.txt (optional: else frame i at i * 0.1 s), poses.txt or poses/NN.txt.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>
#include <sstream>

#include "vitrine/core/error.h"
#include "vitrine/slam/sequence_internal.h"

namespace vitrine::slam::detail {
namespace {

constexpr double kKittiFramePeriod = 0.1;  // s, the nominal 10 Hz

bool AllDigits(const std::string& s) {
  return !s.empty() && s.size() <= 9 && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

// Projection matrices by name ("P0", "P1", ...): "P0: 12 numbers" lines, or unlabelled lines
// of 12 numbers taken as P0, P1, ... in order.
std::map<std::string, cv::Matx34d> ReadKittiCalib(const fs::path& path) {
  RequireReadableFile(path);
  std::istringstream in(ReadFile(path));
  std::map<std::string, cv::Matx34d> out;
  int line_number = 0, unlabelled = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    std::istringstream tokens(line);
    std::vector<std::string> t;
    for (std::string s; tokens >> s;) t.push_back(s);
    if (t.empty() || t[0][0] == '#') continue;
    std::string label;
    std::size_t first = 0;
    if (t[0].back() == ':') {
      label = t[0].substr(0, t[0].size() - 1);
      first = 1;
    } else {
      label = fmt::format("P{}", unlabelled++);
    }
    if (t.size() - first != 12) {
      if (first == 1 && label.rfind('P', 0) != 0) continue;  // other labelled entries (e.g. "Tr:") need not be 3x4
      throw InputError(path.string(), fmt::format("line {}: {} needs 12 numbers (a 3x4 projection matrix), found {}", line_number,
                                                  label, t.size() - first));
    }
    cv::Matx34d P;
    for (int k = 0; k < 12; ++k) {
      std::size_t used = 0;
      double v = 0;
      try {
        v = std::stod(t[first + static_cast<std::size_t>(k)], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != t[first + static_cast<std::size_t>(k)].size() || !std::isfinite(v)) {
        throw InputError(path.string(), fmt::format("line {}: '{}' is not a number", line_number, t[first + static_cast<std::size_t>(k)]));
      }
      P(k / 4, k % 4) = v;
    }
    out[label] = P;
  }
  return out;
}

// times.txt: one timestamp per line, increasing.
std::vector<double> ReadKittiTimes(const fs::path& path) {
  std::istringstream in(ReadFile(path));
  std::vector<double> times;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    std::istringstream tokens(line);
    std::string token;
    if (!(tokens >> token) || token[0] == '#') continue;
    std::size_t used = 0;
    double t = 0;
    try {
      t = std::stod(token, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != token.size() || !std::isfinite(t)) {
      throw InputError(path.string(), fmt::format("line {}: '{}' is not a timestamp", line_number, token));
    }
    if (!times.empty() && !(t > times.back())) {
      throw InputError(path.string(), fmt::format("line {}: timestamp {} is not after the previous one ({}): timestamps out of order",
                                                  line_number, t, times.back()));
    }
    times.push_back(t);
  }
  if (times.empty()) throw InputError(path.string(), "lists no timestamps");
  return times;
}

// poses.txt in the folder, else poses/NN.txt (NN = the folder name's digits, or the only file)
// in the folder or in the KITTI layout's dataset/poses/ (two levels up from sequences/NN).
std::optional<fs::path> FindKittiPoses(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_regular_file(dir / "poses.txt", ec)) return dir / "poses.txt";
  std::string digits;
  for (char c : FolderName(dir)) {
    if (std::isdigit(static_cast<unsigned char>(c))) digits += c;
  }
  const fs::path absolute = fs::absolute(dir, ec).lexically_normal();
  const fs::path normal = absolute.filename().empty() ? absolute.parent_path() : absolute;
  for (const fs::path& poses_dir : {dir / "poses", normal.parent_path().parent_path() / "poses"}) {
    if (!fs::is_directory(poses_dir, ec)) continue;
    if (!digits.empty()) {
      for (const std::string& name : {digits, fmt::format("{:0>2}", digits)}) {
        if (fs::is_regular_file(poses_dir / (name + ".txt"), ec)) return poses_dir / (name + ".txt");
      }
    }
    std::vector<fs::path> txt;
    for (const auto& e : fs::directory_iterator(poses_dir, ec)) {
      if (e.is_regular_file() && e.path().extension() == ".txt") txt.push_back(e.path());
    }
    if (txt.size() == 1) return txt.front();
  }
  return std::nullopt;
}

}  // namespace

std::unique_ptr<Sequence> OpenKitti(const SequenceOptions& o) {
  std::error_code ec;
  if (!fs::is_directory(o.path / "image_0", ec) || !fs::is_directory(o.path / "image_1", ec)) {
    throw InputError(o.path.string(), "not a KITTI odometry sequence (expected image_0/, image_1/ and calib.txt)");
  }
  const fs::path calib_file = o.path / "calib.txt";
  const auto P = ReadKittiCalib(calib_file);
  if (!P.count("P0")) throw InputError(calib_file.string(), "no P0 (the left camera's projection matrix)");
  if (!P.count("P1")) throw InputError(calib_file.string(), "no P1 (the right camera's projection matrix): stereo needs both");
  const cv::Matx34d& P0 = P.at("P0");
  const cv::Matx34d& P1 = P.at("P1");
  if (!(P0(0, 0) > 0 && P0(1, 1) > 0) || std::abs(P1(0, 0) - P0(0, 0)) > 1e-6 * P0(0, 0) ||
      std::abs(P1(1, 2) - P0(1, 2)) > 1e-6 * P0(1, 1)) {
    throw InputError(calib_file.string(), "P0 and P1 are not a rectified pair (same positive focal length and cy)");
  }
  SequenceInfo info;
  info.kind = DatasetKind::kKitti;
  info.mode = SensorMode::kStereo;
  info.camera.fx = P0(0, 0);
  info.camera.fy = P0(1, 1);
  info.camera.cx = P0(0, 2);
  info.camera.cy = P0(1, 2);
  info.baseline = (P0(0, 3) - P1(0, 3)) / P1(0, 0);
  if (!(info.baseline > 0)) {
    throw InputError(calib_file.string(), fmt::format("P1 gives a baseline of {:.4g} m: the right camera must be to the right "
                                                      "(P1[0][3] < 0)", info.baseline));
  }

  // Frames: times.txt gives their count and times; else the PNGs of image_0/, frame i at i * 0.1 s.
  std::vector<FrameFiles> frames;
  std::vector<double> times;
  const fs::path times_file = o.path / "times.txt";
  if (fs::exists(times_file, ec)) {
    times = ReadKittiTimes(times_file);
    for (std::size_t i = 0; i < times.size(); ++i) {
      const std::string name = fmt::format("{:06d}.png", i);
      frames.push_back({times[i], o.path / "image_0" / name, o.path / "image_1" / name, {}, {}});
    }
  } else {
    info.kitti_times_implicit = true;
    std::vector<fs::path> left;
    for (const auto& e : fs::directory_iterator(o.path / "image_0")) {
      if (e.is_regular_file() && e.path().extension() == ".png") left.push_back(e.path());
    }
    std::sort(left.begin(), left.end(), [](const fs::path& a, const fs::path& b) { return NaturalLess(a.filename().string(), b.filename().string()); });
    for (std::size_t i = 0; i < left.size(); ++i) {
      const std::string stem = left[i].stem().string();
      const double index = AllDigits(stem) ? std::stod(stem) : static_cast<double>(i);
      frames.push_back({index * kKittiFramePeriod, left[i], o.path / "image_1" / left[i].filename(), {}, {}});
    }
    for (std::size_t i = 1; i < frames.size(); ++i) {
      if (!(frames[i].timestamp > frames[i - 1].timestamp)) {
        throw InputError(frames[i].image.string(), "frame number repeats an earlier one (mixed numbered and unnumbered names?)");
      }
    }
    if (frames.empty()) throw InputError((o.path / "image_0").string(), "holds no PNG images");
  }
  info.missing_frames = DropMissingFrames(frames, fmt::format("KITTI {}", o.path.string()));
  ApplyFrameWindow(frames, o, info.missing_frames);
  FitCameraToFirstFrame(info, frames.front(), calib_file.string());

  if (const auto poses = FindKittiPoses(o.path)) {
    Trajectory gt = ReadKittiTrajectory(*poses);
    if (!times.empty() && gt.size() != times.size()) {
      throw InputError(poses->string(), fmt::format("has {} poses but {} lists {} frames", gt.size(), times_file.string(), times.size()));
    }
    for (std::size_t k = 0; k < gt.size(); ++k) gt[k].timestamp = times.empty() ? k * kKittiFramePeriod : times[k];
    info.ground_truth = std::move(gt);
  }
  info.frame_count = static_cast<int>(frames.size());
  info.description = fmt::format("KITTI odometry {}, {} frames, {}, baseline {:.4f} m{}{}", FolderName(o.path), info.frame_count,
                                 SizeText(info.camera.width, info.camera.height), info.baseline,
                                 info.kitti_times_implicit ? ", no times.txt (frame i at i x 0.1 s)" : "",
                                 info.ground_truth ? fmt::format(", ground truth ({} poses)", info.ground_truth->size()) : "");
  return MakeFileSequence(std::move(info), std::move(frames), {});
}

}  // namespace vitrine::slam::detail
