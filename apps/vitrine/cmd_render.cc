// vitrine render: pictures of a reconstructed cloud or mesh (PLY, GLB; textured when the file
// carries a texture atlas) from orbit views, without a GPU or a window.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "commands.h"
#include "vitrine/cloud/cloud_io.h"
#include "vitrine/cloud/preview_render.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine::app {

void RegisterRenderCommand(CLI::App& app) {
  struct Args {
    std::string input, output, up = "z";
    std::vector<double> azimuths = {30}, elevations = {25}, pose, intrinsics;
    int width = 640, height = 480, point_radius = 1;
    double fov_deg = 50;
    bool no_shade = false, no_texture = false, compare = false;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand("render", "Picture of a cloud or mesh (PLY, GLB) from orbit views: z-buffered splats / shaded triangles");
  cmd->add_option("input", a->input, "PLY or GLB file (a mesh when it has faces; textured when it has a texture atlas)")->required();
  cmd->add_option("-o,--output", a->output, "PNG/JPG; several views are placed side by side")->required();
  cmd->add_option("--azimuth", a->azimuths, "View azimuths in degrees (comma separated)")->delimiter(',')->capture_default_str();
  cmd->add_option("--elevation", a->elevations, "View elevations in degrees (one, or one per azimuth)")->delimiter(',')->capture_default_str();
  cmd->add_option("--up", a->up, "World up axis: z (floor-plan frames), -y (camera frames, as `reconstruct` without poses writes), y")
      ->check(CLI::IsMember({"z", "y", "-y", "-z"}))->capture_default_str();
  cmd->add_option("--width", a->width, "Width of each view")->capture_default_str();
  cmd->add_option("--height", a->height, "Height of each view")->capture_default_str();
  cmd->add_option("--fov", a->fov_deg, "Horizontal field of view (degrees)")->capture_default_str();
  cmd->add_option("--pose", a->pose,
                  "One view from this camera instead of orbit views: tx,ty,tz,qx,qy,qz,qw (camera-to-world, OpenCV axes, "
                  "TUM trajectory order)")
      ->delimiter(',')->expected(7);
  cmd->add_option("--intrinsics", a->intrinsics, "fx,fy,cx,cy of the view (instead of --fov; e.g. a recorded camera's)")
      ->delimiter(',')->expected(4);
  cmd->add_option("--point-radius", a->point_radius, "Splat half-size for clouds (px)")->capture_default_str();
  cmd->add_flag("--no-shade", a->no_shade, "Flat colours (no head-light shading)");
  cmd->add_flag("--no-texture", a->no_texture, "Textured mesh: show its vertex colours instead of the atlas");
  cmd->add_flag("--compare", a->compare, "Textured mesh: each view twice, vertex colours (left) and texture (right)");
  cmd->callback([a] {
    // Each view is an image plus a z-buffer held at once: cap the sizes before allocating.
    constexpr int kMaxSide = 16384;
    constexpr double kMaxPixels = 1 << 27;  // all views together (~0.4 GB of BGR)
    if (a->width < 1 || a->height < 1 || a->width > kMaxSide || a->height > kMaxSide) {
      throw OptionsError(fmt::format("--width/--height must be in [1, {}], got {}x{}", kMaxSide, a->width, a->height));
    }
    if (!(a->fov_deg > 1 && a->fov_deg < 170)) throw OptionsError("--fov must be in (1, 170) degrees");
    for (double x : a->azimuths) {
      if (!std::isfinite(x)) throw OptionsError(fmt::format("--azimuth: {} is not a finite angle", x));
    }
    for (double x : a->elevations) {
      if (!std::isfinite(x)) throw OptionsError(fmt::format("--elevation: {} is not a finite angle", x));
    }
    for (double x : a->pose) {
      if (!std::isfinite(x)) throw OptionsError(fmt::format("--pose: {} is not a finite number", x));
    }
    for (double x : a->intrinsics) {
      if (!std::isfinite(x)) throw OptionsError(fmt::format("--intrinsics: {} is not a finite number", x));
    }
    if (!a->intrinsics.empty() && !(a->intrinsics[0] > 0 && a->intrinsics[1] > 0)) {
      throw OptionsError("--intrinsics: fx and fy must be > 0");
    }
    if (a->point_radius < 0 || a->point_radius > 20) {
      throw OptionsError(fmt::format("--point-radius must be in [0, 20] px, got {}", a->point_radius));
    }
    const double views_wide = static_cast<double>(a->pose.empty() ? a->azimuths.size() : 1) * (a->compare ? 2 : 1);
    if (views_wide * a->width * a->height > kMaxPixels) {
      throw OptionsError(fmt::format("--width/--height: {} view(s) of {}x{} make more than {:.0f} pixels", views_wide,
                                     a->width, a->height, kMaxPixels));
    }
    if (a->elevations.size() != 1 && a->elevations.size() != a->azimuths.size()) throw OptionsError("give one --elevation or one per --azimuth");
    Eigen::Vector3d up = a->up.back() == 'z' ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitY();
    if (a->up.front() == '-') up = -up;
    const cloud::TexturedMesh textured = cloud::ReadTexturedMeshFile(a->input);
    const cloud::TriangleMesh& mesh = textured.mesh;
    if (mesh.vertices.empty()) throw InputError(a->input, "no vertices");
    {
      const cloud::Bounds b = mesh.ComputeBounds();
      const double extent = (b.max.cast<double>() - b.min.cast<double>()).norm();
      const double far = std::max(b.max.cast<double>().cwiseAbs().maxCoeff(), b.min.cast<double>().cwiseAbs().maxCoeff());
      if (!(extent < 1e30) || !(far < 1e30)) {
        throw InputError(a->input, fmt::format("coordinates reach {:.3g} (extent {:.3g}): too large to render", far, extent));
      }
    }
    const bool use_texture = textured.HasTexture() && !mesh.empty() && !a->no_texture;
    if (a->compare && !use_texture) throw OptionsError(fmt::format("--compare needs a textured mesh ({} has no texture atlas)", a->input));
    const double f = 0.5 * a->width / std::tan(0.5 * a->fov_deg * M_PI / 180);
    PinholeCamera cam{f, f, (a->width - 1) / 2.0, (a->height - 1) / 2.0, a->width, a->height};
    if (!a->intrinsics.empty()) cam = {a->intrinsics[0], a->intrinsics[1], a->intrinsics[2], a->intrinsics[3], a->width, a->height};
    cam.Check("render view");
    std::vector<Eigen::Isometry3d> poses;
    if (!a->pose.empty()) {
      const auto& p = a->pose;
      const Eigen::Quaterniond q(p[6], p[3], p[4], p[5]);
      if (!(q.norm() > 1e-9) || !std::isfinite(q.norm())) throw OptionsError("--pose: the quaternion must be non-zero");
      Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
      t.linear() = q.normalized().toRotationMatrix();
      t.translation() = Eigen::Vector3d(p[0], p[1], p[2]);
      poses.push_back(t);
    }
    cloud::PreviewOptions po;
    po.point_radius = a->point_radius;
    po.shade = !a->no_shade;
    const cloud::PointCloud points = mesh.empty() ? cloud::VerticesAsCloud(mesh) : cloud::PointCloud{};
    const cloud::Bounds bounds = mesh.ComputeBounds();
    for (std::size_t i = 0; poses.empty() && i < a->azimuths.size(); ++i) {
      const double el = a->elevations.size() == 1 ? a->elevations[0] : a->elevations[i];
      poses.push_back(cloud::OrbitView(bounds, cam, a->azimuths[i], el, up));
    }
    std::vector<cv::Mat> views;
    for (const Eigen::Isometry3d& view : poses) {
      if (mesh.empty()) {
        views.push_back(cloud::RenderPoints(points, cam, view, po));
        continue;
      }
      if (!use_texture || a->compare) views.push_back(cloud::RenderMesh(mesh, cam, view, po));
      if (use_texture) views.push_back(cloud::RenderTexturedMesh(textured, cam, view, po));
    }
    cv::Mat out;
    cv::hconcat(views, out);
    WriteImage(a->output, out);
    spdlog::info("{}: {} {}{} rendered in {} view(s) -> {}", a->input, mesh.empty() ? mesh.vertices.size() : mesh.triangles.size(),
                 mesh.empty() ? "points" : "triangles", use_texture ? fmt::format(", atlas {}x{}", textured.atlas.cols, textured.atlas.rows) : "",
                 poses.size(), a->output);
  });
}

}  // namespace vitrine::app
