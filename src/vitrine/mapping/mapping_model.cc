#include "vitrine/mapping/mapping_model.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <type_traits>

#include "vitrine/core/error.h"
#include "vitrine/mapping/hybrid_mlp.h"
#include "vitrine/mapping/models_internal.h"

namespace vitrine::mapping {

namespace internal {

template <typename T>
T Get(const nlohmann::json& j, const char* key, const std::string& what) {
  if (!j.is_object() || !j.contains(key)) throw InputError(what, fmt::format("missing field '{}'", key));
  if constexpr (std::is_integral_v<T>) {
    // nlohmann's get<int> casts a float such as 1e300 unchecked (undefined behaviour).
    const auto& v = j.at(key);
    const bool in_range = v.is_number_unsigned() ? v.template get<std::uint64_t>() <= std::numeric_limits<T>::max()
                          : v.is_number_integer()
                              ? v.template get<std::int64_t>() >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
                                    v.template get<std::int64_t>() <= static_cast<std::int64_t>(std::numeric_limits<T>::max())
                              : false;
    if (!in_range) {
      throw InputError(what, fmt::format("field '{}' must be an integer in [{}, {}]", key, std::numeric_limits<T>::min(),
                                         std::numeric_limits<T>::max()));
    }
  }
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception& e) {
    throw InputError(what, fmt::format("field '{}' has the wrong type ({})", key, e.what()));
  }
}
template int Get<int>(const nlohmann::json&, const char*, const std::string&);
template unsigned Get<unsigned>(const nlohmann::json&, const char*, const std::string&);
template double Get<double>(const nlohmann::json&, const char*, const std::string&);
template std::string Get<std::string>(const nlohmann::json&, const char*, const std::string&);
template std::vector<double> Get<std::vector<double>>(const nlohmann::json&, const char*, const std::string&);

std::vector<Eigen::Vector2d> ImagePoints(const Correspondences& data) {
  std::vector<Eigen::Vector2d> p;
  p.reserve(data.size());
  for (const auto& c : data) p.push_back(c.image);
  return p;
}
std::vector<Eigen::Vector2d> FloorPoints(const Correspondences& data) {
  std::vector<Eigen::Vector2d> p;
  p.reserve(data.size());
  for (const auto& c : data) p.push_back(c.floor);
  return p;
}

}  // namespace internal

std::vector<Eigen::Vector2d> MappingModel::PredictAll(const Correspondences& data) const {
  std::vector<Eigen::Vector2d> out;
  out.reserve(data.size());
  for (const auto& c : data) out.push_back(Predict(c.image));
  return out;
}

void MappingModel::Save(const fs::path& path) const {
  if (!fitted()) throw std::logic_error("MappingModel::Save before Fit");
  nlohmann::json j;
  j["model"] = Name();
  j["format_version"] = 1;
  ToJson(j);
  WriteFileAtomically(path, j.dump(1) + "\n");
}

void PolynomialOptions::Check() const {
  ProblemList p("polynomial mapping options");
  p.Require(degree >= 1 && degree <= 6, fmt::format("degree must be in 1..6 (got {})", degree));
  p.ThrowIfAny();
}

void SvrOptions::Check() const {
  ProblemList p("SVR mapping options");
  p.Require(c > 0, "C must be > 0");
  p.Require(epsilon >= 0, "epsilon must be >= 0");
  p.Require(gamma > 0, "gamma must be > 0");
  p.Require(degree >= 1 && degree <= 10, "degree must be in 1..10");
  p.Require(tolerance > 0, "tolerance must be > 0");
  p.ThrowIfAny();
}

void MlpOptions::Check() const {
  ProblemList p("MLP mapping options");
  p.Require(epochs >= 1, "epochs must be >= 1");
  p.Require(learning_rate > 0 && final_learning_rate > 0, "learning rates must be > 0");
  p.Require(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1, "Adam betas must be in [0, 1)");
  p.Require(adam_epsilon > 0, "Adam epsilon must be > 0");
  p.ThrowIfAny();
}

void HomographyOptions::Check() const {
  ProblemList p("homography mapping options");
  p.Require(ransac_threshold > 0, "RANSAC threshold must be > 0");
  p.Require(ransac_iterations >= 1, "RANSAC iterations must be >= 1");
  p.ThrowIfAny();
}

std::vector<std::string> MappingModelNames() { return {"poly1", "poly2", "poly3", "svr_rbf", "svr_poly", "mlp", "homography"}; }

std::unique_ptr<MappingModel> CreateMappingModel(const std::string& name, const MappingModelOptions& options) {
  if (name.size() == 5 && name.rfind("poly", 0) == 0 && name[4] >= '1' && name[4] <= '6') {
    PolynomialOptions o = options.polynomial;
    o.degree = name[4] - '0';
    return internal::MakePolynomialModel(o);
  }
  if (name == "svr_rbf" || name == "svr_poly") {
    SvrOptions o = name == "svr_rbf" ? options.svr_rbf : options.svr_poly;
    o.kernel = name == "svr_rbf" ? SvrOptions::Kernel::kRbf : SvrOptions::Kernel::kPolynomial;
    return internal::MakeSvrModel(o, name);
  }
  if (name == "mlp") return std::make_unique<HybridMlpModel>(options.mlp);
  if (name == "homography") return internal::MakeHomographyModel(options.homography);
  std::string known;
  for (const auto& n : MappingModelNames()) known += " " + n;
  throw OptionsError(fmt::format("unknown mapping model '{}' (known:{})", name, known));
}

std::unique_ptr<MappingModel> LoadMappingModel(const fs::path& path) { return ParseMappingModel(ReadFile(path), path.string()); }

std::unique_ptr<MappingModel> ParseMappingModel(const std::string& text, const std::string& what) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for numbers like 1e309
    throw InputError(what, fmt::format("not valid JSON ({})", e.what()));
  }
  const auto name = internal::Get<std::string>(j, "model", what);
  const int version = internal::Get<int>(j, "format_version", what);
  if (version != 1) throw InputError(what, fmt::format("unsupported format_version {}", version));
  std::unique_ptr<MappingModel> model;
  try {
    model = CreateMappingModel(name);
  } catch (const OptionsError&) {
    throw InputError(what, fmt::format("unknown model '{}'", name));
  }
  try {
    model->FromJson(j, what);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(what, fmt::format("malformed {} model ({})", name, e.what()));
  }
  return model;
}

Normalizer2d Normalizer2d::Fit(const std::vector<Eigen::Vector2d>& points) {
  Normalizer2d n;
  if (points.empty()) return n;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Vector2d var = Eigen::Vector2d::Zero();
  for (const auto& p : points) var += (p - mean).cwiseAbs2();
  var /= static_cast<double>(points.size());
  n.mean = mean;
  for (int k = 0; k < 2; ++k) n.scale(k) = var(k) > 0 ? std::sqrt(var(k)) : 1.0;
  return n;
}

void Normalizer2d::ToJson(nlohmann::json& j) const {
  j = {{"mean", {mean.x(), mean.y()}}, {"scale", {scale.x(), scale.y()}}};
}

void Normalizer2d::FromJson(const nlohmann::json& j, const std::string& what) {
  const auto m = internal::Get<std::vector<double>>(j, "mean", what);
  const auto s = internal::Get<std::vector<double>>(j, "scale", what);
  if (m.size() != 2 || s.size() != 2 || !(s[0] > 0) || !(s[1] > 0)) throw InputError(what, "malformed normaliser");
  mean = {m[0], m[1]};
  scale = {s[0], s[1]};
}

}  // namespace vitrine::mapping
