#include "vitrine/core/stereo_calibration.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/calib3d.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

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

StereoCalibration ReadCalibrationFields(const std::string& text, const std::string& source) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw InputError(source, "empty file (not a calibration)");
  cv::FileStorage fs;
  bool opened = false;
  try {
    opened = fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
  } catch (const cv::Exception& e) {
    throw InputError(source, fmt::format("cannot parse calibration ({})", e.what()));
  } catch (const std::exception& e) {  // OpenCV's YAML parser lets e.g. std::length_error through
    throw InputError(source, fmt::format("cannot parse calibration ({})", e.what()));
  }
  if (!opened) throw InputError(source, "not an OpenCV FileStorage (YAML/XML) file");
  if (!fs.root().isMap()) {
    throw InputError(source, "the top level must be a map of fields (image_width, image_height, K1, D1, ...)");
  }
  StereoCalibration c;
  auto read_mat = [&](const char* name, bool required) {
    cv::FileNode node = fs[name];
    cv::Mat m;
    if (node.empty() || node.isNone()) {
      if (required) throw InputError(source, fmt::format("missing field {}", name));
      return m;
    }
    // The declared shape is allocated before the data is read: a huge rows/cols would be a
    // multi-gigabyte allocation. Calibration matrices are at most 4 x 4 (1 x 14 for distortion).
    if (node.isMap()) {
      const cv::FileNode rows = node["rows"], cols = node["cols"];
      if (!rows.isInt() || !cols.isInt() || static_cast<int>(rows) < 0 || static_cast<int>(cols) < 0 ||
          static_cast<int>(rows) > kMaxCalibrationMatrixSide || static_cast<int>(cols) > kMaxCalibrationMatrixSide) {
        throw InputError(source, fmt::format("field {} is not a calibration matrix (rows and cols must be integers "
                                             "in 0..{})", name, kMaxCalibrationMatrixSide));
      }
    }
    try {
      node >> m;
    } catch (const cv::Exception& e) {
      throw InputError(source, fmt::format("field {} is not a matrix ({})", name, e.what()));
    }
    if (m.empty() && required) throw InputError(source, fmt::format("field {} is not a matrix", name));
    if (!m.empty()) m.convertTo(m, CV_64F);
    return m;
  };
  auto read_int = [&](const char* name) {
    cv::FileNode node = fs[name];
    if (node.empty() || !node.isInt()) throw InputError(source, fmt::format("missing or non-integer field {}", name));
    return static_cast<int>(node);
  };
  const int width = read_int("image_width");  // sequenced: the first missing field is the one reported
  const int height = read_int("image_height");
  c.image_size = cv::Size(width, height);
  c.K1 = read_mat("K1", true);
  c.D1 = read_mat("D1", true);
  c.K2 = read_mat("K2", true);
  c.D2 = read_mat("D2", true);
  c.R = read_mat("R", true);
  c.T = read_mat("T", true);
  if (c.T.rows == 1 && c.T.cols == 3) c.T = c.T.t();
  c.E = read_mat("E", false);
  c.F = read_mat("F", false);
  c.R1 = read_mat("R1", false);
  c.R2 = read_mat("R2", false);
  c.P1 = read_mat("P1", false);
  c.P2 = read_mat("P2", false);
  c.Q = read_mat("Q", false);
  if (!fs["rms_px"].empty()) c.rms_px = static_cast<double>(fs["rms_px"]);
  return c;
}

}  // namespace

StereoCalibration ParseStereoCalibration(const std::string& text, const std::string& source) {
  StereoCalibration c;
  try {
    c = ReadCalibrationFields(text, source);
  } catch (const cv::Exception& e) {  // e.g. a top level that is a list, not a map of fields
    throw InputError(source, fmt::format("not a stereo calibration file (OpenCV: {})", e.err));
  }
  c.Check(source);
  return c;
}

}  // namespace vitrine
