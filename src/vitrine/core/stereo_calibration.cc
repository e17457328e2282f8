#include "vitrine/core/stereo_calibration.h"

#include <fmt/format.h>

#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <optional>
#include <string_view>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/yaml_input.h"

namespace vitrine {
namespace {

// Largest rows or cols a matrix field of the file may declare (D1/D2 have up to 14 coefficients).
constexpr int kMaxCalibrationMatrixSide = 16;

std::string Shape(const cv::Mat& m) { return m.empty() ? "empty" : fmt::format("{}x{}", m.rows, m.cols); }

void RequireMatrix(const cv::Mat& m, int rows, int cols, const std::string& name, const std::string& source) {
  if (m.rows != rows || m.cols != cols) {
    throw InputError(source, fmt::format("{} must be {}x{}, found {}", name, rows, cols, Shape(m)));
  }
  if (m.channels() != 1) throw InputError(source, fmt::format("{} must have one channel", name));
  cv::Mat d;
  m.convertTo(d, CV_64F);
  if (!cv::checkRange(d)) throw InputError(source, fmt::format("{} contains NaN or infinite values", name));
}

void RequireDistortion(const cv::Mat& m, const std::string& name, const std::string& source) {
  const int n = static_cast<int>(m.total());
  const bool vector_shape = m.rows == 1 || m.cols == 1;
  if (m.empty() || !vector_shape || (n != 4 && n != 5 && n != 8 && n != 12 && n != 14)) {
    throw InputError(source, fmt::format("{} must be a vector of 4, 5, 8, 12 or 14 coefficients, found {}", name, Shape(m)));
  }
  cv::Mat d;
  m.convertTo(d, CV_64F);
  if (!cv::checkRange(d)) throw InputError(source, fmt::format("{} contains NaN or infinite values", name));
}

}  // namespace

double StereoCalibration::BaselineX() const { return T.empty() ? 0.0 : T.at<double>(0); }

double StereoCalibration::BaselineLength() const { return T.empty() ? 0.0 : cv::norm(T); }

double StereoCalibration::RectifiedFocal() const {
  if (!P1.empty()) return P1.at<double>(0, 0);
  return K1.empty() ? 0.0 : K1.at<double>(0, 0);
}

void StereoCalibration::Check(const std::string& source) const {
  if (image_size.width <= 0 || image_size.height <= 0) {
    throw InputError(source, fmt::format("image size must be positive, found {}x{}", image_size.width, image_size.height));
  }
  if (image_size.width > kMaxImageSide || image_size.height > kMaxImageSide ||
      static_cast<std::int64_t>(image_size.width) * image_size.height > kMaxImagePixels) {
    throw InputError(source, fmt::format("image size {}x{} (image_width, image_height) is beyond the limit ({} per side, "
                                         "{} Mpixel)", image_size.width, image_size.height, kMaxImageSide,
                                         kMaxImagePixels >> 20));
  }
  RequireMatrix(K1, 3, 3, "K1", source);
  RequireMatrix(K2, 3, 3, "K2", source);
  RequireDistortion(D1, "D1", source);
  RequireDistortion(D2, "D2", source);
  RequireMatrix(R, 3, 3, "R", source);
  RequireMatrix(T, 3, 1, "T", source);
  for (const auto* k : {&K1, &K2}) {
    const cv::Mat_<double> K(*k);
    if (K(0, 0) <= 0 || K(1, 1) <= 0 || K(2, 2) != 1.0 || K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0) {
      throw InputError(source, fmt::format("{} is not an intrinsic matrix (positive focal lengths, last row 0 0 1)",
                                           k == &K1 ? "K1" : "K2"));
    }
  }
  const cv::Mat_<double> Rd(R);
  if (cv::norm(Rd * Rd.t() - cv::Mat::eye(3, 3, CV_64F)) > 1e-5 || std::abs(cv::determinant(Rd) - 1.0) > 1e-5) {
    throw InputError(source, "R is not a rotation matrix (R*R^T != I or det != 1)");
  }
  if (cv::norm(T) <= 0) throw InputError(source, "T is zero: the two cameras coincide");
  if (!E.empty()) RequireMatrix(E, 3, 3, "E", source);
  if (!F.empty()) RequireMatrix(F, 3, 3, "F", source);
  const bool any_rect = !R1.empty() || !R2.empty() || !P1.empty() || !P2.empty() || !Q.empty();
  if (any_rect) {
    RequireMatrix(R1, 3, 3, "R1", source);
    RequireMatrix(R2, 3, 3, "R2", source);
    RequireMatrix(P1, 3, 4, "P1", source);
    RequireMatrix(P2, 3, 4, "P2", source);
    RequireMatrix(Q, 4, 4, "Q", source);
    if (P1.at<double>(0, 0) <= 0) throw InputError(source, "P1 has a non-positive focal length");
  }
}

StereoCalibration StereoCalibration::Ideal(cv::Size size, double focal, double cx, double cy, double baseline) {
  StereoCalibration c;
  c.image_size = size;
  c.K1 = (cv::Mat_<double>(3, 3) << focal, 0, cx, 0, focal, cy, 0, 0, 1);
  c.K2 = c.K1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -baseline, 0, 0);
  const cv::Mat_<double> tx = (cv::Mat_<double>(3, 3) << 0, 0, 0, 0, 0, baseline, 0, -baseline, 0);
  c.E = tx * c.R;
  c.F = c.K2.inv().t() * c.E * c.K1.inv();
  c.R1 = cv::Mat::eye(3, 3, CV_64F);
  c.R2 = cv::Mat::eye(3, 3, CV_64F);
  c.P1 = (cv::Mat_<double>(3, 4) << focal, 0, cx, 0, 0, focal, cy, 0, 0, 0, 1, 0);
  c.P2 = (cv::Mat_<double>(3, 4) << focal, 0, cx, -focal * baseline, 0, focal, cy, 0, 0, 0, 1, 0);
  c.Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -cx, 0, 1, 0, -cy, 0, 0, 0, focal, 0, 0, 1.0 / baseline, 0);
  c.rms_px = 0;
  return c;
}

void SaveStereoCalibration(const fs::path& path, const StereoCalibration& calib) {
  calib.Check(path.string());
  WriteAtomically(path, [&](const fs::path& tmp) {
    cv::FileStorage fs(tmp.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) throw InputError(path.string(), "cannot open for writing");
    fs << "image_width" << calib.image_size.width << "image_height" << calib.image_size.height;
    fs << "K1" << calib.K1 << "D1" << calib.D1 << "K2" << calib.K2 << "D2" << calib.D2;
    fs << "R" << calib.R << "T" << calib.T;
    if (!calib.E.empty()) fs << "E" << calib.E;
    if (!calib.F.empty()) fs << "F" << calib.F;
    if (calib.HasRectification()) {
      fs << "R1" << calib.R1 << "R2" << calib.R2 << "P1" << calib.P1 << "P2" << calib.P2 << "Q" << calib.Q;
    }
    fs << "rms_px" << calib.rms_px;
    fs.release();
  });
}

StereoCalibration LoadStereoCalibration(const fs::path& path) {
  RequireReadableFile(path);
  return ParseStereoCalibration(ReadFile(path), path.string());
}

namespace {

// One matrix field: a map with rows, cols, dt and data (OpenCV's `!!opencv-matrix` in YAML, a
// "type_id": "opencv-matrix" object in JSON; the tag itself is not required, as with OpenCV).
// An absent (or null) field is an empty matrix; rows or cols 0 read as an empty matrix too.
cv::Mat ReadMatrix(const YAML::Node& root, const char* name, bool required, const std::string& source) {
  const YAML::Node node = root[name];
  if (!node.IsDefined() || node.IsNull()) {
    if (required) throw InputError(source, fmt::format("missing field {}", name));
    return {};
  }
  const std::string at = YamlLineSuffix(node);
  if (!node.IsMap()) throw InputError(source, fmt::format("field {} is not a matrix (rows, cols, dt, data){}", name, at));
  // Checked before anything is allocated. Calibration matrices are at most 4 x 4 (1 x 14 for distortion).
  const auto rows = YamlInteger(node["rows"]), cols = YamlInteger(node["cols"]);
  if (!rows || !cols || *rows < 0 || *cols < 0 || *rows > kMaxCalibrationMatrixSide ||
      *cols > kMaxCalibrationMatrixSide) {
    throw InputError(source, fmt::format("field {} is not a calibration matrix (rows and cols must be integers in 0..{}){}",
                                         name, kMaxCalibrationMatrixSide, at));
  }
  // dt: OpenCV's element type, optionally prefixed by the channel count ("d", "f", "3d").
  const YAML::Node dt_node = node["dt"];
  const std::string dt = dt_node.IsDefined() && dt_node.IsScalar() ? dt_node.Scalar() : std::string();
  size_t digits = 0;
  while (digits < dt.size() && dt[digits] >= '0' && dt[digits] <= '9') ++digits;
  static constexpr std::string_view kTypes = "ucwsifd";
  if (dt.size() != digits + 1 || kTypes.find(dt.back()) == std::string_view::npos || digits > 2) {
    throw InputError(source, fmt::format("field {}: dt must be one of u, c, w, s, i, f, d (the element type){}", name, at));
  }
  if (digits > 0 && std::stoi(dt.substr(0, digits)) != 1) {
    throw InputError(source, fmt::format("{} must have one channel (dt {}){}", name, dt, at));
  }
  const int type = std::array{CV_8U, CV_8S, CV_16U, CV_16S, CV_32S, CV_32F, CV_64F}[kTypes.find(dt.back())];
  const YAML::Node data = node["data"];
  if (!data.IsDefined() || !data.IsSequence()) {
    throw InputError(source, fmt::format("field {}: data must be a list of numbers{}", name, at));
  }
  const std::int64_t total = *rows * *cols;
  if (static_cast<std::int64_t>(data.size()) != total) {
    throw InputError(source, fmt::format("field {}: data has {} values, rows x cols is {} x {} = {}{}", name,
                                         data.size(), *rows, *cols, total, at));
  }
  if (total == 0) {
    if (required) throw InputError(source, fmt::format("field {} is not a matrix (it is empty){}", name, at));
    return {};
  }
  cv::Mat values(static_cast<int>(*rows), static_cast<int>(*cols), CV_64F);
  for (std::int64_t i = 0; i < total; ++i) {
    const std::optional<double> v = YamlNumber(data[static_cast<size_t>(i)]);
    if (!v) {
      throw InputError(source, fmt::format("field {}: data value {} is not a number{}", name, i + 1,
                                           YamlLineSuffix(data[static_cast<size_t>(i)])));
    }
    if (!std::isfinite(*v)) throw InputError(source, fmt::format("{} contains NaN or infinite values{}", name, at));
    values.at<double>(static_cast<int>(i)) = *v;
  }
  // Stored as the file's element type (rounded and saturated as OpenCV's reader does), used as double.
  cv::Mat typed, m;
  values.convertTo(typed, type);
  typed.convertTo(m, CV_64F);
  if (!cv::checkRange(m)) throw InputError(source, fmt::format("{} contains NaN or infinite values{}", name, at));
  return m;
}

int ReadInt(const YAML::Node& root, const char* name, const std::string& source) {
  const std::optional<std::int64_t> v = YamlInteger(root[name]);
  if (!v || *v < std::numeric_limits<int>::min() || *v > std::numeric_limits<int>::max()) {
    throw InputError(source, fmt::format("missing or non-integer field {}{}", name, YamlLineSuffix(root[name])));
  }
  return static_cast<int>(*v);
}

StereoCalibration ReadCalibrationFields(const std::string& text, const std::string& source) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw InputError(source, "empty file (not a calibration)");
  const size_t first = text.find_first_not_of(" \t\r\n\xEF\xBB\xBF");
  if (first != std::string::npos && text.compare(first, 1, "<") == 0) {
    // OpenCV's XML reader crashes on malformed files (it is not given untrusted text any more).
    throw InputError(source, "XML calibration files are not read; save the calibration as OpenCV YAML "
                             "(cv::FileStorage(\"calib.yaml\", cv::FileStorage::WRITE)) or JSON");
  }
  const YAML::Node root = ParseUntrustedYaml(text, source);
  if (!root.IsMap()) {
    throw InputError(source, "the top level must be a map of fields (image_width, image_height, K1, D1, ...)");
  }
  StereoCalibration c;
  const int width = ReadInt(root, "image_width", source);  // sequenced: the first missing field is the one reported
  const int height = ReadInt(root, "image_height", source);
  c.image_size = cv::Size(width, height);
  c.K1 = ReadMatrix(root, "K1", true, source);
  c.D1 = ReadMatrix(root, "D1", true, source);
  c.K2 = ReadMatrix(root, "K2", true, source);
  c.D2 = ReadMatrix(root, "D2", true, source);
  c.R = ReadMatrix(root, "R", true, source);
  c.T = ReadMatrix(root, "T", true, source);
  if (c.T.rows == 1 && c.T.cols == 3) c.T = c.T.t();
  c.E = ReadMatrix(root, "E", false, source);
  c.F = ReadMatrix(root, "F", false, source);
  c.R1 = ReadMatrix(root, "R1", false, source);
  c.R2 = ReadMatrix(root, "R2", false, source);
  c.P1 = ReadMatrix(root, "P1", false, source);
  c.P2 = ReadMatrix(root, "P2", false, source);
  c.Q = ReadMatrix(root, "Q", false, source);
  const YAML::Node rms = root["rms_px"];
  if (rms.IsDefined() && !rms.IsNull()) {
    const std::optional<double> v = YamlNumber(rms);
    if (!v) throw InputError(source, fmt::format("rms_px must be a number{}", YamlLineSuffix(rms)));
    c.rms_px = *v;
  }
  return c;
}

}  // namespace

StereoCalibration ParseStereoCalibration(const std::string& text, const std::string& source) {
  StereoCalibration c;
  try {
    c = ReadCalibrationFields(text, source);
  } catch (const YAML::Exception& e) {  // not expected (every node is checked before use), but the file's fault
    throw InputError(source, fmt::format("not a stereo calibration file ({}){}", e.msg,
                                         e.mark.is_null() ? "" : fmt::format(" (line {})", e.mark.line + 1)));
  } catch (const cv::Exception& e) {
    throw InputError(source, fmt::format("not a stereo calibration file (OpenCV: {})", e.err));
  }
  c.Check(source);
  return c;
}

}  // namespace vitrine
