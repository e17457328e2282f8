#pragma once
// Factories and JSON helpers shared by the model implementations (not public API).
#include <nlohmann/json.hpp>

#include "vitrine/mapping/mapping_model.h"

namespace vitrine::mapping::internal {

std::unique_ptr<MappingModel> MakePolynomialModel(const PolynomialOptions& options);
std::unique_ptr<MappingModel> MakeSvrModel(const SvrOptions& options, const std::string& name);
std::unique_ptr<MappingModel> MakeHomographyModel(const HomographyOptions& options);
// A fitted homography model from a known image -> floor matrix.
std::unique_ptr<MappingModel> MakeHomographyModel(const HomographyOptions& options, const Eigen::Matrix3d& image_to_floor);

// j[key] as T; throws InputError(what, ...) when missing or of the wrong type.
template <typename T>
T Get(const nlohmann::json& j, const char* key, const std::string& what);

std::vector<Eigen::Vector2d> ImagePoints(const Correspondences& data);
std::vector<Eigen::Vector2d> FloorPoints(const Correspondences& data);

}  // namespace vitrine::mapping::internal
