#include "vitrine/pose/plane_camera_io.h"

#include <fmt/format.h>

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::pose {
namespace {

// The optional image width/height (0 = unknown): an integer, so that a float such as 1e300 is not
// cast to int unchecked (undefined behaviour in nlohmann's get<int>).
int ImageSide(const nlohmann::json& j, const char* key, const std::string& name) {
  if (!j.contains(key)) return 0;
  const auto& v = j.at(key);
  if (!v.is_number_integer() || v.get<std::int64_t>() < 0 || v.get<std::int64_t>() > std::numeric_limits<int>::max()) {
    throw InputError(name, fmt::format("{} must be a non-negative integer", key));
  }
  return v.get<int>();
}

}  // namespace

// {"fx","fy","cx","cy","width","height","plane_from_camera": 16 numbers row-major 4x4}.
PlaneCamera ReadPlaneCamera(const fs::path& path) { return ParsePlaneCamera(ReadFile(path), path.string()); }

PlaneCamera ParsePlaneCamera(const std::string& text, const std::string& name) {
  PlaneCamera g;
  try {
    const auto j = nlohmann::json::parse(text);
    g.camera = {j.at("fx").get<double>(), j.at("fy").get<double>(), j.at("cx").get<double>(), j.at("cy").get<double>(), ImageSide(j, "width", name), ImageSide(j, "height", name)};
    const auto m = j.at("plane_from_camera").get<std::vector<double>>();
    if (m.size() != 16) throw InputError(name, "plane_from_camera must have 16 numbers (row-major 4x4)");
    Eigen::Matrix4d t;
    for (int i = 0; i < 16; ++i) t(i / 4, i % 4) = m[i];
    g.plane_from_camera.matrix() = t;
    const Eigen::Matrix3d r = g.plane_from_camera.linear();
    if ((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-3) throw InputError(name, "plane_from_camera's rotation is not orthonormal");
  } catch (const nlohmann::json::exception& e) {
    throw InputError(name, fmt::format("malformed plane camera ({})", e.what()));
  }
  if (!(g.camera.fx > 0 && g.camera.fy > 0)) throw InputError(name, "focal lengths must be > 0");
  return g;
}

void WritePlaneCamera(const std::filesystem::path& path, const PlaneCamera& g) {
  nlohmann::json j = {{"fx", g.camera.fx}, {"fy", g.camera.fy}, {"cx", g.camera.cx}, {"cy", g.camera.cy},
                      {"width", g.camera.width}, {"height", g.camera.height}};
  std::vector<double> m(16);
  for (int i = 0; i < 16; ++i) m[i] = g.plane_from_camera.matrix()(i / 4, i % 4);
  j["plane_from_camera"] = m;
  WriteFileAtomically(path, j.dump(1) + "\n");
}

}  // namespace vitrine::pose
