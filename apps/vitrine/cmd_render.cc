// vitrine render: pictures of a reconstructed cloud or mesh (PLY) from orbit views,
// without a GPU or a window.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <opencv2/imgproc.hpp>

#include "commands.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/preview_render.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine::app {

void RegisterRenderCommand(CLI::App& app) {
  struct Args {
    std::string input, output, up = "z";
    std::vector<double> azimuths = {30}, elevations = {25};
    int width = 640, height = 480, point_radius = 1;
    double fov_deg = 50;
    bool no_shade = false;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand("render", "Picture of a cloud or mesh (PLY) from orbit views: z-buffered splats / shaded triangles");
  cmd->add_option("input", a->input, "PLY file (a mesh when it has faces)")->required();
  cmd->add_option("-o,--output", a->output, "PNG/JPG; several views are placed side by side")->required();
  cmd->add_option("--azimuth", a->azimuths, "View azimuths in degrees (comma separated)")->delimiter(',')->capture_default_str();
  cmd->add_option("--elevation", a->elevations, "View elevations in degrees (one, or one per azimuth)")->delimiter(',')->capture_default_str();
  cmd->add_option("--up", a->up, "World up axis: z (floor-plan frames), -y (camera frames, as `reconstruct` without poses writes), y")
      ->check(CLI::IsMember({"z", "y", "-y", "-z"}))->capture_default_str();
  cmd->add_option("--width", a->width, "Width of each view")->capture_default_str();
  cmd->add_option("--height", a->height, "Height of each view")->capture_default_str();
  cmd->add_option("--fov", a->fov_deg, "Horizontal field of view (degrees)")->capture_default_str();
  cmd->add_option("--point-radius", a->point_radius, "Splat half-size for clouds (px)")->capture_default_str();
  cmd->add_flag("--no-shade", a->no_shade, "Flat colours (no head-light shading)");
  cmd->callback([a] {
    if (!(a->fov_deg > 1 && a->fov_deg < 170)) throw OptionsError("--fov must be in (1, 170) degrees");
    if (a->elevations.size() != 1 && a->elevations.size() != a->azimuths.size()) throw OptionsError("give one --elevation or one per --azimuth");
    Eigen::Vector3d up = a->up.back() == 'z' ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitY();
    if (a->up.front() == '-') up = -up;
    const cloud::TriangleMesh mesh = cloud::ReadPlyMesh(a->input);
    if (mesh.vertices.empty()) throw InputError(a->input, "no vertices");
    const double f = 0.5 * a->width / std::tan(0.5 * a->fov_deg * M_PI / 180);
    const PinholeCamera cam{f, f, (a->width - 1) / 2.0, (a->height - 1) / 2.0, a->width, a->height};
    cam.Check("render view");
    cloud::PreviewOptions po;
    po.point_radius = a->point_radius;
    po.shade = !a->no_shade;
    const cloud::PointCloud points = mesh.empty() ? cloud::VerticesAsCloud(mesh) : cloud::PointCloud{};
    const cloud::Bounds bounds = mesh.ComputeBounds();
    std::vector<cv::Mat> views;
    for (std::size_t i = 0; i < a->azimuths.size(); ++i) {
      const double el = a->elevations.size() == 1 ? a->elevations[0] : a->elevations[i];
      const Eigen::Isometry3d view = cloud::OrbitView(bounds, cam, a->azimuths[i], el, up);
      views.push_back(mesh.empty() ? cloud::RenderPoints(points, cam, view, po) : cloud::RenderMesh(mesh, cam, view, po));
    }
    cv::Mat out;
    cv::hconcat(views, out);
    WriteImage(a->output, out);
    spdlog::info("{}: {} {} rendered in {} view(s) -> {}", a->input, mesh.empty() ? mesh.vertices.size() : mesh.triangles.size(),
                 mesh.empty() ? "points" : "triangles", views.size(), a->output);
  });
}

}  // namespace vitrine::app
