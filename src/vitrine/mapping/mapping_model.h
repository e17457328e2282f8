#pragma once
// One interface for every image -> floor mapping model: Fit on correspondences,
// Predict (u, v) -> (X, Y), Save / Load as JSON files.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "vitrine/core/camera.h"
#include "vitrine/core/file_util.h"
#include "vitrine/mapping/correspondence.h"

namespace vitrine::mapping {

class MappingModel {
 public:
  virtual ~MappingModel() = default;
  // Registry name ("poly2", "svr_rbf", "homography", ...), stored in the JSON file.
  virtual std::string Name() const = 0;
  // Throws InputError (named "correspondences") for degenerate data.
  virtual void Fit(const Correspondences& data) = 0;
  // Throws std::logic_error when called before Fit/Load.
  virtual Eigen::Vector2d Predict(const Eigen::Vector2d& uv) const = 0;
  virtual bool fitted() const = 0;

  std::vector<Eigen::Vector2d> PredictAll(const Correspondences& data) const;

  // Parameters (options + fitted state) as JSON; FromJson throws InputError naming `what`.
  virtual void ToJson(nlohmann::json& j) const = 0;
  virtual void FromJson(const nlohmann::json& j, const std::string& what) = 0;

  // {"model": Name(), "format_version": 1, ...ToJson()} written atomically.
  void Save(const fs::path& path) const;
};

// Per-model options (defaults chosen for inputs in pixels, outputs in metres).
struct PolynomialOptions {
  int degree = 2;  // 1..6
  void Check() const;
};

struct SvrOptions {
  enum class Kernel { kRbf, kPolynomial };
  Kernel kernel = Kernel::kRbf;
  double c = 100.0;        // box constraint (outputs are standardised)
  double epsilon = 0.005;  // insensitive tube, in standardised output units
  double gamma = 0.5;      // inputs are standardised
  int degree = 3;          // polynomial kernel (gamma * x.y + coef0)^degree
  double coef0 = 1.0;
  double tolerance = 1e-3;
  void Check() const;
};

struct MlpOptions {
  int epochs = 3000;           // full-batch Adam steps
  double learning_rate = 0.02;
  double final_learning_rate = 0.001;  // cosine decay to this
  double beta1 = 0.9, beta2 = 0.999, adam_epsilon = 1e-8;
  unsigned seed = 1;
  void Check() const;
};

struct HomographyOptions {
  double ransac_threshold = 0.05;  // in floor units (m): inlier distance
  int ransac_iterations = 2000;
  unsigned seed = 1;               // OpenCV's RNG is reset to this before RANSAC: deterministic fits
  void Check() const;
};

struct MappingModelOptions {
  PolynomialOptions polynomial;  // degree is overridden by the name poly1/poly2/poly3
  // Defaults tuned by 3-fold cross-validation on the synthetic floor (the polynomial
  // kernel with a large C converges very slowly in libsvm and gains nothing).
  SvrOptions svr_rbf{SvrOptions::Kernel::kRbf, 100.0, 0.005, 0.5};
  SvrOptions svr_poly{SvrOptions::Kernel::kPolynomial, 1.0, 0.005, 0.5};
  MlpOptions mlp;
  HomographyOptions homography;
};

// The registered names, in table order: poly1 poly2 poly3 svr_rbf svr_poly mlp homography.
std::vector<std::string> MappingModelNames();
// Throws OptionsError for an unknown name.
std::unique_ptr<MappingModel> CreateMappingModel(const std::string& name, const MappingModelOptions& options = {});
// The calibrated homography: image -> floor (Z = 0) from the camera's intrinsics and its
// pose w.r.t. the floor (floor frame Z up, camera above it), no correspondences needed.
// Throws InputError (named "camera") when the floor plane passes through the camera.
std::unique_ptr<MappingModel> HomographyFromCamera(const PinholeCamera& camera, const Eigen::Isometry3d& floor_from_camera);

// Reads a file written by Save; throws InputError naming it when it is malformed.
std::unique_ptr<MappingModel> LoadMappingModel(const fs::path& path);
// The same, from the file's text (`name` is used in error messages).
std::unique_ptr<MappingModel> ParseMappingModel(const std::string& text, const std::string& name);

// Affine standardisation of 2-D points: (p - mean) / scale per coordinate.
struct Normalizer2d {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Vector2d scale = Eigen::Vector2d::Ones();
  static Normalizer2d Fit(const std::vector<Eigen::Vector2d>& points);
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const { return (p - mean).cwiseQuotient(scale); }
  Eigen::Vector2d Invert(const Eigen::Vector2d& q) const { return q.cwiseProduct(scale) + mean; }
  void ToJson(nlohmann::json& j) const;
  void FromJson(const nlohmann::json& j, const std::string& what);
};

}  // namespace vitrine::mapping
