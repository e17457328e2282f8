// EuRoC MAV sequences (ASL layout): mav0/cam0 and mav0/cam1 with data.csv, data/ and
// sensor.yaml (pinhole, radial-tangential, T_BS). The pairs are undistorted and rectified here.
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "vitrine/calib/rectifier.h"
#include "vitrine/core/error.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/core/yaml_input.h"
#include "vitrine/slam/sequence_internal.h"

namespace vitrine::slam::detail {
namespace {

struct EurocCamera {
  PinholeCamera camera;
  std::vector<double> distortion;  // k1 k2 p1 p2 [k3]
  Eigen::Isometry3d body_from_sensor = Eigen::Isometry3d::Identity();  // T_BS
};

std::vector<double> YamlNumbers(const YAML::Node& root, const char* key, std::size_t min_count, std::size_t max_count,
                                const fs::path& file) {
  const YAML::Node node = root[key];
  if (!node.IsDefined() || !node.IsSequence()) throw InputError(file.string(), fmt::format("missing list '{}'", key));
  std::vector<double> out;
  for (const auto& v : node) {
    const std::optional<double> x = YamlNumber(v);
    if (!x || !std::isfinite(*x)) throw InputError(file.string(), fmt::format("'{}' holds a non-number{}", key, YamlLineSuffix(v)));
    out.push_back(*x);
  }
  if (out.size() < min_count || out.size() > max_count) {
    throw InputError(file.string(), fmt::format("'{}' has {} numbers, expected {}{}", key, out.size(), min_count,
                                                max_count > min_count ? fmt::format(" to {}", max_count) : ""));
  }
  return out;
}

std::string YamlText(const YAML::Node& root, const char* key) {
  const YAML::Node node = root[key];
  return node.IsDefined() && node.IsScalar() ? node.Scalar() : std::string();
}

EurocCamera ReadEurocSensor(const fs::path& file) {
  RequireReadableFile(file);
  const YAML::Node root = ParseUntrustedYaml(ReadFile(file), file.string());
  if (!root.IsMap()) throw InputError(file.string(), "expected a YAML map (EuRoC sensor.yaml)");
  const std::string model = YamlText(root, "camera_model"), distortion = YamlText(root, "distortion_model");
  if (model != "pinhole") throw InputError(file.string(), fmt::format("camera_model '{}' is not supported (pinhole only)", model));
  if (distortion != "radial-tangential" && distortion != "radtan") {
    throw InputError(file.string(), fmt::format("distortion_model '{}' is not supported (radial-tangential only)", distortion));
  }
  EurocCamera c;
  const std::vector<double> k = YamlNumbers(root, "intrinsics", 4, 4, file);
  const std::vector<double> size = YamlNumbers(root, "resolution", 2, 2, file);
  c.distortion = YamlNumbers(root, "distortion_coefficients", 4, 5, file);
  if (!(k[0] > 0 && k[1] > 0)) throw InputError(file.string(), "intrinsics: the focal lengths must be positive");
  if (!(size[0] >= 1 && size[1] >= 1 && size[0] <= 65536 && size[1] <= 65536) || size[0] != std::floor(size[0]) ||
      size[1] != std::floor(size[1])) {
    throw InputError(file.string(), "resolution must be two positive integers [width, height]");
  }
  c.camera = {k[0], k[1], k[2], k[3], static_cast<int>(size[0]), static_cast<int>(size[1])};
  const YAML::Node tbs = root["T_BS"];
  if (!tbs.IsDefined() || !tbs.IsMap()) throw InputError(file.string(), "missing T_BS (rows, cols, data)");
  const std::vector<double> t = YamlNumbers(tbs, "data", 16, 16, file);
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = t[static_cast<std::size_t>(i)];
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3 || r.determinant() < 0 ||
      (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9) {
    throw InputError(file.string(), "T_BS is not a rigid transform (rotation + translation, last row 0 0 0 1)");
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  c.body_from_sensor.linear() = svd.matrixU() * svd.matrixV().transpose();  // the nearest rotation (stored to ~1e-9)
  c.body_from_sensor.translation() = m.topRightCorner<3, 1>();
  return c;
}

struct EurocImage {
  std::int64_t ns = 0;
  std::string file;
};

std::int64_t ParseNs(const std::string& token, bool& ok) {
  std::size_t used = 0;
  std::int64_t v = 0;
  try {
    v = std::stoll(token, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  ok = used == token.size() && !token.empty();
  return v;
}

// Comma-separated fields of every data line ('#' lines are comments), with line numbers.
template <typename Row>
void ForEachCsvRow(const fs::path& path, Row&& row) {
  std::istringstream in(ReadFile(path));
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos || line[line.find_first_not_of(" \t")] == '#') continue;
    std::vector<std::string> fields;
    std::stringstream ss(line);
    for (std::string f; std::getline(ss, f, ',');) {
      const std::size_t a = f.find_first_not_of(" \t"), b = f.find_last_not_of(" \t");
      fields.push_back(a == std::string::npos ? std::string() : f.substr(a, b - a + 1));
    }
    row(fields, line_number);
  }
}

std::vector<EurocImage> ReadEurocImageList(const fs::path& csv) {
  RequireReadableFile(csv);
  std::vector<EurocImage> list;
  ForEachCsvRow(csv, [&](const std::vector<std::string>& f, int line) {
    bool ok = false;
    EurocImage e;
    if (f.size() >= 2) e.ns = ParseNs(f[0], ok);
    if (!ok || f[1].empty()) throw InputError(csv.string(), fmt::format("line {}: expected 'timestamp_ns,filename'", line));
    if (!list.empty() && e.ns <= list.back().ns) {
      throw InputError(csv.string(), fmt::format("line {}: timestamp {} is not after the previous one ({}): timestamps out of order",
                                                 line, e.ns, list.back().ns));
    }
    e.file = f[1];
    list.push_back(std::move(e));
  });
  if (list.empty()) throw InputError(csv.string(), "lists no images");
  return list;
}

double NsToSeconds(std::int64_t ns) {
  return static_cast<double>(ns / 1000000000) + static_cast<double>(ns % 1000000000) * 1e-9;
}

// mav0/state_groundtruth_estimate0/data.csv (body = IMU frame in the world) -> the cam0 poses.
std::optional<Trajectory> ReadEurocStateGroundTruth(const fs::path& csv, const Eigen::Isometry3d& body_from_cam0) {
  RequireReadableFile(csv);
  Trajectory out;
  std::int64_t last_ns = 0;
  ForEachCsvRow(csv, [&](const std::vector<std::string>& f, int line) {
    bool ok = f.size() >= 8;
    std::int64_t ns = 0;
    double v[7] = {};
    if (ok) ns = ParseNs(f[0], ok);
    for (int k = 0; ok && k < 7; ++k) {
      std::size_t used = 0;
      try {
        v[k] = std::stod(f[static_cast<std::size_t>(k + 1)], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      ok = used == f[static_cast<std::size_t>(k + 1)].size() && std::isfinite(v[k]);
    }
    if (!ok) throw InputError(csv.string(), fmt::format("line {}: expected 'timestamp_ns,px,py,pz,qw,qx,qy,qz,...'", line));
    if (!out.empty() && ns < last_ns) {
      throw InputError(csv.string(), fmt::format("line {}: timestamp {} is before the previous one: timestamps out of order", line, ns));
    }
    if (!out.empty() && ns == last_ns) return;  // a repeated sample
    const Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
    if (!(q.norm() > 0.5)) throw InputError(csv.string(), fmt::format("line {}: the quaternion is not a rotation", line));
    Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
    world_from_body.linear() = q.normalized().toRotationMatrix();
    world_from_body.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    out.push_back({NsToSeconds(ns), world_from_body * body_from_cam0});
    last_ns = ns;
  });
  if (out.empty()) return std::nullopt;
  return out;
}

cv::Mat CvMatrix(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.at<double>(i, j) = m(i, j);
  }
  return out;
}

cv::Mat DistortionRow(const std::vector<double>& d) {
  cv::Mat out(1, static_cast<int>(d.size()), CV_64F);
  for (std::size_t i = 0; i < d.size(); ++i) out.at<double>(0, static_cast<int>(i)) = d[i];
  return out;
}

}  // namespace

std::unique_ptr<Sequence> OpenEuroc(const SequenceOptions& o) {
  std::error_code ec;
  const bool is_mav0 = FolderName(o.path) == "mav0" && fs::is_directory(o.path / "cam0", ec);
  const fs::path mav0 = is_mav0 ? o.path : o.path / "mav0";
  fs::path sequence_dir = o.path;
  if (is_mav0) {
    const fs::path absolute = fs::absolute(o.path, ec).lexically_normal();
    sequence_dir = (absolute.filename().empty() ? absolute.parent_path() : absolute).parent_path();
  }
  if (!fs::is_directory(mav0 / "cam0", ec) || !fs::is_directory(mav0 / "cam1", ec)) {
    throw InputError(o.path.string(), "not a EuRoC MAV sequence (expected mav0/cam0 and mav0/cam1)");
  }
  const fs::path yaml0 = mav0 / "cam0" / "sensor.yaml", yaml1 = mav0 / "cam1" / "sensor.yaml";
  const EurocCamera cam0 = ReadEurocSensor(yaml0), cam1 = ReadEurocSensor(yaml1);
  if (cam0.camera.width != cam1.camera.width || cam0.camera.height != cam1.camera.height) {
    throw InputError(yaml1.string(), fmt::format("resolution {} differs from cam0's {}", SizeText(cam1.camera.width, cam1.camera.height),
                                                 SizeText(cam0.camera.width, cam0.camera.height)));
  }

  // cv::stereoRectify's R, T: x_cam1 = R x_cam0 + T, i.e. cam1_from_cam0 = T_BS1^-1 T_BS0.
  const Eigen::Isometry3d cam1_from_cam0 = cam1.body_from_sensor.inverse() * cam0.body_from_sensor;
  StereoCalibration calib;
  calib.image_size = cv::Size(cam0.camera.width, cam0.camera.height);
  calib.K1 = cv::Mat(cam0.camera.K());
  calib.K2 = cv::Mat(cam1.camera.K());
  calib.D1 = DistortionRow(cam0.distortion);
  calib.D2 = DistortionRow(cam1.distortion);
  calib.R = CvMatrix(cam1_from_cam0.linear());
  const Eigen::Vector3d t = cam1_from_cam0.translation();
  calib.T = (cv::Mat_<double>(3, 1) << t.x(), t.y(), t.z());
  calib.Check(yaml1.string());
  auto rectifier = std::make_shared<const calib::Rectifier>(calib, /*alpha=*/0.0);
  const StereoCalibration& rect = rectifier->calibration();

  SequenceInfo info;
  info.kind = DatasetKind::kEuroc;
  info.mode = SensorMode::kStereo;
  const cv::Mat_<double> P1(rect.P1), P2(rect.P2);
  info.camera = {P1(0, 0), P1(1, 1), P1(0, 2), P1(1, 2), calib.image_size.width, calib.image_size.height};
  info.baseline = -P2(0, 3) / P2(0, 0);
  if (!(info.baseline > 0)) {
    throw InputError(yaml1.string(), fmt::format("cam1 is not to the right of cam0 (rectified baseline {:.4g} m)", info.baseline));
  }
  info.rectified_from_camera = IsometryFromCv(rect.R1);

  const std::vector<EurocImage> left = ReadEurocImageList(mav0 / "cam0" / "data.csv");
  const std::vector<EurocImage> right = ReadEurocImageList(mav0 / "cam1" / "data.csv");
  std::vector<double> ta, tb;
  for (const auto& e : left) ta.push_back(NsToSeconds(e.ns));
  for (const auto& e : right) tb.push_back(NsToSeconds(e.ns));
  std::vector<FrameFiles> frames;
  for (const auto& [a, b] : AssociateByTime(ta, tb, o.max_association_dt)) {
    frames.push_back({ta[a], mav0 / "cam0" / "data" / left[a].file, mav0 / "cam1" / "data" / right[b].file, {}, {}});
  }
  if (frames.empty()) {
    throw InputError((mav0 / "cam1" / "data.csv").string(),
                     fmt::format("no cam1 image is within {:g} s of a cam0 image", o.max_association_dt));
  }
  if (frames.size() < left.size()) spdlog::info("EuRoC {}: {} cam0 images have no cam1 partner", o.path.string(), left.size() - frames.size());
  info.missing_frames = DropMissingFrames(frames, fmt::format("EuRoC {}", o.path.string()));
  ApplyFrameWindow(frames, o, info.missing_frames);
  FitCameraToFirstFrame(info, frames.front(), yaml0.string());

  const fs::path derived_gt = sequence_dir / "groundtruth" / "cam0_pose_tum.txt";
  const fs::path state_gt = mav0 / "state_groundtruth_estimate0" / "data.csv";
  std::string gt_source;
  if (fs::is_regular_file(derived_gt, ec)) {
    info.ground_truth = ReadTumTrajectory(derived_gt, /*allow_repeated_timestamps=*/true);
    gt_source = derived_gt.filename().string();
  } else if (fs::is_regular_file(state_gt, ec)) {
    info.ground_truth = ReadEurocStateGroundTruth(state_gt, cam0.body_from_sensor);
    if (!info.ground_truth) spdlog::info("{}: no ground-truth samples", state_gt.string());
    gt_source = "state_groundtruth_estimate0";
  }
  info.frame_count = static_cast<int>(frames.size());
  info.description = fmt::format("EuRoC MAV {}, {} frames, {}, rectified, baseline {:.4f} m{}", FolderName(sequence_dir), info.frame_count,
                                 SizeText(info.camera.width, info.camera.height), info.baseline,
                                 info.ground_truth ? fmt::format(", ground truth ({} poses, {})", info.ground_truth->size(), gt_source) : "");
  FileSequenceOptions fo;
  fo.rectifier = std::move(rectifier);
  return MakeFileSequence(std::move(info), std::move(frames), fo);
}

}  // namespace vitrine::slam::detail
