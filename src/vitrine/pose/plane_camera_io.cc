#include "vitrine/pose/plane_camera_io.h"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::pose {

// {"fx","fy","cx","cy","width","height","plane_from_camera": 16 numbers row-major 4x4}.
PlaneCamera ReadPlaneCamera(const fs::path& path) {
  PlaneCamera g;
  try {
    const auto j = nlohmann::json::parse(ReadFile(path));
    g.camera = {j.at("fx").get<double>(), j.at("fy").get<double>(), j.at("cx").get<double>(), j.at("cy").get<double>(), j.value("width", 0), j.value("height", 0)};
    const auto m = j.at("plane_from_camera").get<std::vector<double>>();
    if (m.size() != 16) throw InputError(path.string(), "plane_from_camera must have 16 numbers (row-major 4x4)");
    Eigen::Matrix4d t;
    for (int i = 0; i < 16; ++i) t(i / 4, i % 4) = m[i];
    g.plane_from_camera.matrix() = t;
    const Eigen::Matrix3d r = g.plane_from_camera.linear();
    if ((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-3) throw InputError(path.string(), "plane_from_camera's rotation is not orthonormal");
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string(), fmt::format("malformed plane camera ({})", e.what()));
  }
  if (!(g.camera.fx > 0 && g.camera.fy > 0)) throw InputError(path.string(), "focal lengths must be > 0");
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
