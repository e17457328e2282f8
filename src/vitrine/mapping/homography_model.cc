// Plane-to-plane homography image -> floor, fitted with RANSAC (cv::findHomography):
// the exact model for a pinhole camera without distortion viewing a planar floor.
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "vitrine/core/error.h"
#include "vitrine/mapping/models_internal.h"

namespace vitrine::mapping::internal {
namespace {

class HomographyModel final : public MappingModel {
 public:
  explicit HomographyModel(const HomographyOptions& options) : options_(options) { options_.Check(); }
  // An already known image -> floor homography (e.g. from a calibrated camera).
  HomographyModel(const HomographyOptions& options, const Eigen::Matrix3d& image_to_floor) : HomographyModel(options) {
    if (!image_to_floor.allFinite() || std::abs(image_to_floor.determinant()) < 1e-300) {
      throw InputError("homography", "H is singular or not finite");
    }
    h_ = image_to_floor / image_to_floor.norm();
    fitted_ = true;
  }
  std::string Name() const override { return "homography"; }
  bool fitted() const override { return fitted_; }

  void Fit(const Correspondences& data) override {
    RequireNonDegenerate(data, 4, "correspondences");
    std::vector<cv::Point2d> src, dst;
    for (const auto& c : data) {
      src.emplace_back(c.image.x(), c.image.y());
      dst.emplace_back(c.floor.x(), c.floor.y());
    }
    // OpenCV's RANSAC draws from the thread's default RNG: reset it so fits are reproducible.
    cv::theRNG().state = options_.seed == 0 ? 0x12345678ull : options_.seed;
    cv::Mat mask;
    cv::Mat h = cv::findHomography(src, dst, cv::RANSAC, options_.ransac_threshold, mask, options_.ransac_iterations, 0.999);
    if (h.empty()) throw InputError("correspondences", "degenerate correspondences: no homography fits them");
    h.convertTo(h, CV_64F);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) h_(r, c) = h.at<double>(r, c);
    if (!h_.allFinite() || std::abs(h_.determinant()) < 1e-300) throw InputError("correspondences", "degenerate correspondences: singular homography");
    h_ /= h_.norm();
    inliers_ = cv::countNonZero(mask);
    fitted_ = true;
  }

  Eigen::Vector2d Predict(const Eigen::Vector2d& uv) const override {
    if (!fitted_) throw std::logic_error("homography used before Fit");
    const Eigen::Vector3d p = h_ * uv.homogeneous();
    // A pixel above the horizon has no floor point.
    if (std::abs(p.z()) < 1e-15) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
    return p.hnormalized();
  }

  void ToJson(nlohmann::json& j) const override {
    std::vector<double> h(9);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) h[3 * r + c] = h_(r, c);
    j["H"] = h;
    j["ransac_threshold"] = options_.ransac_threshold;
    j["inliers"] = inliers_;
  }

  void FromJson(const nlohmann::json& j, const std::string& what) override {
    const auto h = Get<std::vector<double>>(j, "H", what);
    if (h.size() != 9) throw InputError(what, "H must have 9 numbers (row-major 3x3)");
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) h_(r, c) = h[3 * r + c];
    if (!h_.allFinite() || std::abs(h_.determinant()) < 1e-300) throw InputError(what, "H is singular or not finite");
    options_.ransac_threshold = Get<double>(j, "ransac_threshold", what);
    inliers_ = j.value("inliers", 0);
    fitted_ = true;
  }

 private:
  HomographyOptions options_;
  Eigen::Matrix3d h_ = Eigen::Matrix3d::Identity();
  int inliers_ = 0;
  bool fitted_ = false;
};

}  // namespace

std::unique_ptr<MappingModel> MakeHomographyModel(const HomographyOptions& options) { return std::make_unique<HomographyModel>(options); }
std::unique_ptr<MappingModel> MakeHomographyModel(const HomographyOptions& options, const Eigen::Matrix3d& image_to_floor) {
  return std::make_unique<HomographyModel>(options, image_to_floor);
}

}  // namespace vitrine::mapping::internal

namespace vitrine::mapping {

std::unique_ptr<MappingModel> HomographyFromCamera(const PinholeCamera& camera, const Eigen::Isometry3d& floor_from_camera) {
  camera.Check("camera");
  // Pixel ~ K [r1 r2 t] (X, Y, 1) for floor points, with [R t] = camera_from_floor.
  const Eigen::Isometry3d cf = floor_from_camera.inverse();
  Eigen::Matrix3d k;
  k << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1;
  Eigen::Matrix3d image_from_floor;
  image_from_floor << cf.linear().col(0), cf.linear().col(1), cf.translation();
  image_from_floor = k * image_from_floor;
  if (std::abs(image_from_floor.determinant()) < 1e-12 * std::pow(image_from_floor.norm(), 3))
    throw InputError("camera", "the camera lies in the floor plane: no homography");
  return internal::MakeHomographyModel({}, image_from_floor.inverse());
}

}  // namespace vitrine::mapping
