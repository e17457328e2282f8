// `vitrine reconstruct`, `vitrine filter`, `vitrine mesh`, `vitrine measure`: dense point clouds and meshes.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include <optional>

#include "commands.h"
#include "vitrine/calib/chessboard.h"
#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/cloud_io.h"
#include "vitrine/cloud/filters.h"
#include "vitrine/cloud/measure.h"
#include "vitrine/cloud/poisson.h"
#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::app {
namespace {

// Numeric options, checked in the words of their flags before any library call: NaN, inf and
// values out of range are refused (not taken as "off", and not reported later under the
// library's field names).
class FlagChecks {
 public:
  // finite and >= 0 (0 usually means "off")
  FlagChecks& NonNegative(const char* flag, double v, const char* note = "") {
    problems_.Require(std::isfinite(v) && v >= 0, fmt::format("{} must be a finite number >= 0{}, got {}", flag, note, v));
    return *this;
  }
  FlagChecks& Positive(const char* flag, double v) {
    problems_.Require(std::isfinite(v) && v > 0, fmt::format("{} must be a finite number > 0, got {}", flag, v));
    return *this;
  }
  FlagChecks& IntRange(const char* flag, long long v, long long lo, long long hi) {
    problems_.Require(v >= lo && v <= hi, fmt::format("{} must be in [{}, {}], got {}", flag, lo, hi, v));
    return *this;
  }
  FlagChecks& Require(bool ok, const std::string& problem) {
    problems_.Require(ok, problem);
    return *this;
  }
  void ThrowIfAny() const { problems_.ThrowIfAny(); }

 private:
  ProblemList problems_{"options"};
};

// Runs library work `fn` on data read from `file`. The library names what it was given
// generically ("cloud", "point cloud", "depth"): such an InputError is re-attributed to `file`,
// and both it and an OptionsError (e.g. a resource cap) are prefixed with `step`, the flag
// (and value) whose work found the problem, so that the message names the file and the flag.
template <typename Fn>
decltype(auto) OnInput(const std::string& file, const std::string& step, Fn&& fn) {
  auto with_step = [&](std::string_view problem) {
    return step.empty() ? std::string(problem) : fmt::format("{}: {}", step, problem);
  };
  try {
    return fn();
  } catch (const InputError& e) {
    std::string_view problem = e.what();
    if (e.input() == file) throw;
    if (problem.starts_with(e.input()) && problem.substr(e.input().size()).starts_with(": ")) {
      problem.remove_prefix(e.input().size() + 2);
    }
    // "cloud" and "point cloud" are the file itself; other names ("mask", "Poisson mesh") stay.
    const bool generic = e.input() == "cloud" || e.input() == "point cloud";
    throw InputError(file, with_step(generic ? std::string(problem) : fmt::format("{}: {}", e.input(), problem)));
  } catch (const OptionsError& e) {
    throw OptionsError(with_step(fmt::format("{} (with {})", e.what(), file)));
  }
}

std::string Step(const char* flag, double value) { return fmt::format("{} {}", flag, value); }

// Q, P1 and K1 hold the principal point and focal length of the image size the rig was
// calibrated (and rectified) at: applied to an image of another size they give a distorted
// cloud, so refuse it, naming both files.
void RequireCalibratedSize(const StereoCalibration& calib, const std::string& calib_path, const cv::Mat& image,
                           const std::string& image_path) {
  if (calib.image_size.area() > 0 && image.size() != calib.image_size) {
    throw InputError(image_path, fmt::format("is {}x{}, but {} was calibrated for {}x{} images", image.cols, image.rows,
                                             calib_path, calib.image_size.width, calib.image_size.height));
  }
}

PinholeCamera ParseIntrinsics(const std::string& text, cv::Size size) {
  const std::vector<double> v = ParseNumbers(text, "--intrinsics", 4, "fx,fy,cx,cy");
  for (double x : v) {
    if (!std::isfinite(x)) throw OptionsError(fmt::format("--intrinsics: {} is not a finite number", x));
  }
  if (!(v[0] > 0 && v[1] > 0)) throw OptionsError("--intrinsics: fx and fy must be > 0");
  PinholeCamera cam;
  cam.fx = v[0];
  cam.fy = v[1];
  cam.cx = v[2];
  cam.cy = v[3];
  cam.width = size.width;
  cam.height = size.height;
  return cam;
}

void WriteMesh(const std::string& path, const cloud::TriangleMesh& mesh, bool ascii, bool draco) {
  cloud::MeshFileOptions o;
  o.ascii = ascii;
  o.glb.draco = draco;
  cloud::WriteMeshFile(path, mesh, o);
  spdlog::info("wrote {} ({} vertices, {} triangles{})", path, mesh.vertices.size(), mesh.triangles.size(),
               draco ? ", Draco" : "");
}

// Texture atlas of `mesh` from `views`, written as a textured .glb/.obj/.ply.
void WriteTexturedMesh(const std::string& path, const cloud::TriangleMesh& mesh, const std::vector<cloud::TextureView>& views,
                       const cloud::TextureAtlasOptions& options, bool ascii, bool draco) {
  const auto t0 = std::chrono::steady_clock::now();
  const cloud::TexturedMesh textured = cloud::BuildTextureAtlas(mesh, views, options);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto& st = textured.stats;
  spdlog::info("texture atlas {}x{} from {} view(s) in {:.2f} s: {} charts, {:.1f} % of the surface textured "
               "({} triangles; {} from vertex colours), {:.3g} texels per pixel, {:.0f} % of the atlas used",
               textured.atlas.cols, textured.atlas.rows, views.size(), seconds, st.charts, 100 * st.textured_fraction,
               st.textured_triangles, st.fallback_triangles, st.texel_scale, 100 * st.atlas_fill);
  if (options.level_exposure) {
    double lo = 1, hi = 1;
    for (const auto& g : st.view_gains) {
      for (double x : g) lo = std::min(lo, x), hi = std::max(hi, x);
    }
    spdlog::info("exposure levelling: view gains {:.3f}..{:.3f}", lo, hi);
  }
  cloud::MeshFileOptions o;
  o.ascii = ascii;
  o.glb.draco = draco;
  cloud::WriteTexturedMeshFile(path, textured, o);
  const bool glb = cloud::FormatFromExtension(path, {cloud::FileFormat::kGlb, cloud::FileFormat::kObj, cloud::FileFormat::kPly}) ==
                   cloud::FileFormat::kGlb;
  std::vector<std::uint32_t> first;
  textured.MergedVertexIndex(&first);  // .obj/.ply store each position once, with UVs per corner
  spdlog::info("wrote {} ({} vertices, {} triangles{}{})", path, glb ? textured.mesh.vertices.size() : first.size(),
               textured.mesh.triangles.size(), draco ? ", Draco" : "",
               glb ? ", atlas embedded" : ", atlas " + cloud::AtlasImagePath(path).string());
}

// Sharpness of a colour frame (variance of the Laplacian of its grey image): motion blur lowers it.
double Sharpness(const cv::Mat& bgr) {
  cv::Mat grey, lap;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::Laplacian(grey, lap, CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(lap, mean, stddev);
  return stddev[0] * stddev[0];
}

Eigen::Vector3f ParseVector3(const std::string& text, const std::string& option) {
  const std::vector<double> v = ParseNumbers(text, option, 3, "x,y,z");
  for (double x : v) {
    if (!std::isfinite(x) || std::abs(x) > 1e30) throw OptionsError(fmt::format("{}: {} is not a finite coordinate", option, x));
  }
  return Eigen::Vector3d(v[0], v[1], v[2]).cast<float>();
}

// The Poisson options shared by `reconstruct --mesh-method poisson` and `mesh`.
void AddPoissonOptions(CLI::App* cmd, cloud::PoissonOptions& o, const std::string& prefix) {
  cmd->add_option("--" + prefix + "depth", o.depth, "Poisson octree depth (grid of at most 2^depth cells per side)")
      ->capture_default_str();
  cmd->add_option("--" + prefix + "trim", o.density_quantile,
                  "Remove the Poisson vertices whose density is below this quantile (0 = keep all)")
      ->capture_default_str();
}

// Open3D's Poisson refuses depths below 2 (PoissonOptions::Check allows the same range).
constexpr int kMinPoissonDepth = 2, kMaxPoissonDepth = 16;

// The Poisson options in flag names (`prefix`: "" for `mesh`, "poisson-" for `reconstruct`).
void CheckPoissonFlags(FlagChecks& checks, const cloud::PoissonOptions& o, const std::string& prefix) {
  const std::string depth = "--" + prefix + "depth", trim = "--" + prefix + "trim";
  checks.IntRange(depth.c_str(), o.depth, kMinPoissonDepth, kMaxPoissonDepth);
  checks.Require(o.density_quantile >= 0 && o.density_quantile < 1,
                 fmt::format("{} must be in [0, 1), got {}", trim, o.density_quantile));
}

cloud::TriangleMesh RunPoisson(const cloud::PointCloud& c, const cloud::PoissonOptions& o) {
  cloud::PoissonStats st;
  cloud::TriangleMesh mesh = cloud::PoissonReconstruct(c, o, &st);
  if (st.estimated_normals) {
    spdlog::info("normals estimated (radius {:.4g}) and oriented {}", st.normal_radius,
                 o.sensor_position ? "towards the sensor" : "by consistent tangent planes");
  }
  spdlog::info("Poisson depth {}: {} vertices, {} removed below density quantile {} ({:.3g})", o.depth,
               st.poisson_vertices, st.removed_vertices, o.density_quantile, st.density_threshold);
  return mesh;
}

cv::Mat AsBgr(const cv::Mat& image) {
  if (image.empty() || image.type() == CV_8UC3) return image;
  cv::Mat out;
  if (image.channels() == 1) cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else if (image.channels() == 4) cv::cvtColor(image, out, cv::COLOR_BGRA2BGR);
  else throw InputError("colour image", "must be grey, BGR or BGRA");
  return out;
}

void WriteCloud(const std::string& path, const cloud::PointCloud& cloud, bool ascii,
                const Eigen::Vector3d& viewpoint = Eigen::Vector3d::Zero()) {
  cloud::CloudFileOptions o;
  o.ascii = ascii;
  o.viewpoint = viewpoint;
  cloud::WriteCloudFile(path, cloud, o);
  spdlog::info("wrote {} ({} points{}{})", path, cloud.size(), cloud.HasColors() ? ", colours" : "",
               cloud.HasNormals() ? ", normals" : "");
}

}  // namespace

void RegisterCloudCommands(CLI::App& app) {
  // reconstruct
  {
    struct Args {
      std::string depth_dir, rgb_dir, disparity, left, calib, intrinsics, poses, mask, output = "cloud.ply", mesh;
      std::string local_map, global_map;
      cloud::LocalGlobalMapOptions maps;
      std::string mesh_method = "tsdf";
      double depth_scale = 5000.0, voxel = 0, normals_radius = 0;
      bool ascii = false, draco = false, texture = false;
      int texture_stride = 10, texture_max_views = 64;
      cloud::TextureAtlasOptions atlas;
      cloud::BackprojectOptions backproject;
      cloud::RgbdFrameOptions frames;
      cloud::TsdfOptions tsdf;
      cloud::PoissonOptions poisson;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("reconstruct", "Depth frames or a disparity map (+ calibration, poses) -> coloured point cloud (PLY/PCD) and mesh");
    cmd->add_option("--depth", args->depth_dir, "Folder of depth frames (TUM 16-bit PNG = m * --depth-scale, or PFM metres)");
    cmd->add_option("--rgb", args->rgb_dir, "Folder of colour frames for --depth (matched by timestamp file names, else by order)");
    cmd->add_option("--disparity", args->disparity, "Disparity map of a rectified pair (PFM, or KITTI 16-bit PNG)");
    cmd->add_option("--left", args->left, "Rectified left image: the colours for --disparity");
    cmd->add_option("--calib", args->calib, "Calibration (calib.yaml): Q/P1 for --disparity, K1 for --depth");
    cmd->add_option("--intrinsics", args->intrinsics, "fx,fy,cx,cy of the depth camera (instead of --calib)");
    cmd->add_option("--poses", args->poses, "TUM trajectory (camera-to-world) giving each depth frame's pose by timestamp");
    cmd->add_option("--mask", args->mask, "8-bit mask (same size): only pixels != 0 become points (--disparity, or every depth frame)");
    cmd->add_option("--depth-scale", args->depth_scale, "PNG depth units per metre")->capture_default_str();
    cmd->add_option("--min-depth", args->backproject.min_depth, "Nearest depth kept (m)")->capture_default_str();
    cmd->add_option("--max-depth", args->backproject.max_depth, "Farthest depth kept (m)")->capture_default_str();
    cmd->add_option("--stride", args->backproject.stride, "Use every n-th pixel")->capture_default_str();
    cmd->add_option("--voxel", args->voxel, "Voxel-grid downsampling of the result (m; 0 = off)");
    cmd->add_option("--local-map", args->local_map,
                    "Also feed the --depth frames to the bounded local/global maps and write the high-resolution local map "
                    "(around the last keyframe; people under --mask and voxels later seen through left out) here (.ply/.pcd)");
    cmd->add_option("--global-map", args->global_map, "... and the low-resolution map of everything seen here (.ply/.pcd)");
    cmd->add_option("--local-voxel", args->maps.local.voxel_size, "Local map voxel (m)")->capture_default_str();
    cmd->add_option("--global-voxel", args->maps.global.voxel_size, "Global map voxel (m)")->capture_default_str();
    cmd->add_option("--local-radius", args->maps.local_radius, "Local map radius around the keyframe (m)")->capture_default_str();
    cmd->add_option("--normals", args->normals_radius, "Estimate normals within this radius (m; 0 = off), oriented to the cameras");
    cmd->add_option("-o,--output", args->output, "Output cloud (.ply, .pcd, or .glb points)")->capture_default_str();
    cmd->add_option("--mesh", args->mesh, "Also write a mesh (.glb or .ply; .obj with --texture), made by --mesh-method");
    cmd->add_option("--mesh-method", args->mesh_method,
                    "tsdf: fuse the depth into a TSDF, marching cubes; poisson: Poisson surface of the final cloud "
                    "(normals from --normals, else estimated and oriented towards the cameras)")
        ->check(CLI::IsMember({"tsdf", "poisson"}))
        ->capture_default_str();
    cmd->add_option("--tsdf-voxel", args->tsdf.voxel_size, "TSDF voxel size (m)")->capture_default_str();
    cmd->add_option("--tsdf-trunc", args->tsdf.truncation, "TSDF truncation distance (m)")->capture_default_str();
    AddPoissonOptions(cmd, args->poisson, "poisson-");
    cmd->add_flag("--texture", args->texture,
                  "Texture the --mesh from the colour frames (best view per surface patch) instead of vertex colours: "
                  ".glb embeds the atlas, .obj (+ .mtl) and .ply write <stem>_texture.png beside");
    cmd->add_option("--texture-stride", args->texture_stride,
                    "One texture view per N depth frames: the sharpest colour frame (variance of the Laplacian) of each N")
        ->capture_default_str();
    cmd->add_option("--texture-max-views", args->texture_max_views,
                    "At most this many texture views (the stride grows to fit; each view holds its colour and depth "
                    "frame in memory)")
        ->capture_default_str();
    cmd->add_option("--texture-size", args->atlas.max_atlas_size, "Largest atlas side (texels); charts are scaled down to fit")
        ->capture_default_str();
    cmd->add_option("--texture-scale", args->atlas.texel_scale, "Atlas texels per frame pixel (before fitting)")
        ->capture_default_str();
    cmd->add_flag("--texture-pot", args->atlas.power_of_two, "Power-of-two atlas sides (for WebGL 1 viewers)");
    cmd->add_flag("!--no-exposure-levelling", args->atlas.level_exposure,
                  "Keep each view's colours as they are (default: per-view gains level the frames' exposure and white "
                  "balance where views overlap)");
    cmd->add_flag("--draco", args->draco, "Compress the .glb mesh with Draco (KHR_draco_mesh_compression)");
    cmd->add_flag("--ascii", args->ascii, "Write ASCII PLY / PCD instead of binary");
    cmd->callback([args] {
      const Args& a = *args;
      FlagChecks checks;
      checks.Positive("--depth-scale", a.depth_scale)
          .NonNegative("--min-depth", a.backproject.min_depth)
          .Positive("--max-depth", a.backproject.max_depth)
          .Require(!(a.backproject.max_depth <= a.backproject.min_depth), "--max-depth must be > --min-depth")
          .IntRange("--stride", a.backproject.stride, 1, 1 << 16)
          .NonNegative("--voxel", a.voxel, " (0 = off)")
          .NonNegative("--normals", a.normals_radius, " (0 = off)");
      if (!a.local_map.empty() || !a.global_map.empty()) {
        checks.Positive("--local-voxel", a.maps.local.voxel_size)
            .Positive("--global-voxel", a.maps.global.voxel_size)
            .Positive("--local-radius", a.maps.local_radius);
      }
      if (!a.mesh.empty() && a.mesh_method == "tsdf") {
        checks.Positive("--tsdf-voxel", a.tsdf.voxel_size).Positive("--tsdf-trunc", a.tsdf.truncation);
        checks.Require(!(a.tsdf.truncation < a.tsdf.voxel_size), "--tsdf-trunc must be >= --tsdf-voxel");
        // Each ray allocates at most 64 blocks (8 voxels each) of its truncation band.
        checks.Require(!(a.tsdf.truncation > 256 * a.tsdf.voxel_size), "--tsdf-trunc must be at most 256 x --tsdf-voxel");
      }
      if (!a.mesh.empty() && a.mesh_method == "poisson") CheckPoissonFlags(checks, a.poisson, "poisson-");
      if (a.texture) {
        checks.IntRange("--texture-size", a.atlas.max_atlas_size, 64, 32768)
            .Require(!a.atlas.power_of_two || (a.atlas.max_atlas_size & (a.atlas.max_atlas_size - 1)) == 0,
                     "--texture-pot needs a power-of-two --texture-size")
            .Require(a.atlas.texel_scale > 0 && a.atlas.texel_scale <= 16,
                     fmt::format("--texture-scale must be in (0, 16], got {}", a.atlas.texel_scale));
      }
      checks.ThrowIfAny();
      if (!a.intrinsics.empty()) ParseIntrinsics(a.intrinsics, {});  // bad numbers refused before any input is read
      // The input the cloud comes from, for messages about it.
      const std::string source = a.disparity.empty() ? a.depth_dir : a.disparity;
      cloud::PointCloud result;
      std::unique_ptr<cloud::TsdfVolume> volume;
      if (a.draco && a.mesh.empty()) throw OptionsError("--draco compresses the --mesh .glb: give --mesh");
      if (a.texture && a.mesh.empty()) throw OptionsError("--texture textures the --mesh: give --mesh");
      // Check the file names and options before the (long) reconstruction.
      if (!a.mesh.empty()) {
        const auto format = a.texture ? cloud::FormatFromExtension(a.mesh, {cloud::FileFormat::kGlb, cloud::FileFormat::kObj, cloud::FileFormat::kPly})
                                      : cloud::FormatFromExtension(a.mesh, {cloud::FileFormat::kGlb, cloud::FileFormat::kPly});
        if (a.draco && format != cloud::FileFormat::kGlb) throw OptionsError("--draco needs a .glb --mesh");
      }
      if (a.texture) {
        a.atlas.Check();
        if (a.texture_stride < 1) throw OptionsError("--texture-stride must be >= 1");
        if (a.texture_max_views < 1) throw OptionsError("--texture-max-views must be >= 1");
        if (!a.disparity.empty() && a.left.empty()) throw OptionsError("--texture with --disparity needs the --left image");
        if (a.disparity.empty() && a.rgb_dir.empty()) throw OptionsError("--texture with --depth needs the --rgb frames");
      }
      std::vector<cloud::TextureView> views;
      cloud::FormatFromExtension(a.output, {cloud::FileFormat::kPly, cloud::FileFormat::kPcd, cloud::FileFormat::kGlb});
      std::optional<cloud::LocalGlobalMap> maps;
      if (!a.local_map.empty() || !a.global_map.empty()) {
        if (a.depth_dir.empty()) throw OptionsError("--local-map / --global-map take --depth frames");
        for (const auto& path : {a.local_map, a.global_map}) {
          if (!path.empty()) cloud::FormatFromExtension(path, {cloud::FileFormat::kPly, cloud::FileFormat::kPcd});
        }
        cloud::LocalGlobalMapOptions mo = a.maps;
        mo.min_depth = a.backproject.min_depth;
        mo.max_depth = a.backproject.max_depth;
        maps.emplace(mo);  // checks the options
      }
      if (!a.mesh.empty() && a.mesh_method == "poisson") a.poisson.Check();
      if (!a.mesh.empty() && a.mesh_method == "tsdf") {
        cloud::TsdfOptions to = a.tsdf;
        to.min_depth = a.backproject.min_depth;
        to.max_depth = a.backproject.max_depth;
        volume = std::make_unique<cloud::TsdfVolume>(to);
      }
      Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();
      const cv::Mat mask = a.mask.empty() ? cv::Mat() : ReadImage(a.mask, 0);
      if (!a.disparity.empty()) {
        if (!a.depth_dir.empty()) throw OptionsError("give either --depth or --disparity, not both");
        if (a.calib.empty()) throw OptionsError("--disparity needs --calib");
        const StereoCalibration calib = LoadStereoCalibration(a.calib);
        const cv::Mat disparity = ReadDisparity(a.disparity);
        RequireCalibratedSize(calib, a.calib, disparity, a.disparity);
        if (!mask.empty() && mask.size() != disparity.size()) {
          throw InputError(a.mask, fmt::format("is {}x{}, but the disparity map {} is {}x{}", mask.cols, mask.rows,
                                               a.disparity, disparity.cols, disparity.rows));
        }
        const cv::Mat left = a.left.empty() ? cv::Mat() : ReadImage(a.left, 1);
        if (!left.empty() && left.size() != disparity.size()) {
          throw InputError(a.left, fmt::format("is {}x{}, but the disparity map {} is {}x{}", left.cols, left.rows,
                                               a.disparity, disparity.cols, disparity.rows));
        }
        PinholeCamera cam;
        if (calib.HasRectification() && !calib.Q.empty()) {
          result = OnInput(a.disparity, "", [&] { return cloud::DisparityToCloud(disparity, left, calib.Q, a.backproject, mask); });
          cam = PinholeCamera::FromK(calib.P1.colRange(0, 3), disparity.size());
        } else {
          cam = PinholeCamera::FromK(calib.K1, disparity.size());
          result = OnInput(a.disparity, "", [&] {
            return cloud::DepthToCloud(cloud::DisparityToDepth(disparity, cam.fx, calib.BaselineLength()), left, cam,
                                       a.backproject, mask);
          });
        }
        if (volume || a.texture) {
          const cv::Mat depth = cloud::DisparityToDepth(disparity, cam.fx, calib.BaselineLength());
          const cv::Mat bgr = AsBgr(left);
          if (volume) {
            OnInput(a.disparity, Step("--tsdf-voxel", a.tsdf.voxel_size),
                    [&] { volume->Integrate(depth, bgr, cam, Eigen::Isometry3d::Identity(), mask); });
          }
          // The one view the cloud was made from textures the mesh.
          if (a.texture) views.push_back({bgr, depth, mask, cam, Eigen::Isometry3d::Identity()});
        }
      } else if (!a.depth_dir.empty()) {
        Trajectory trajectory;
        if (!a.poses.empty()) trajectory = ReadTumTrajectory(a.poses);
        const auto frames = cloud::ListRgbdFrames(a.depth_dir, a.rgb_dir, a.poses.empty() ? nullptr : &trajectory, a.frames);
        Progress progress("back-projecting", frames.size());
        Eigen::Vector3d centre_sum = Eigen::Vector3d::Zero();
        // Texture views: the sharpest colour frame of each block of `stride` frames (bounded memory).
        const std::size_t stride = std::max<std::size_t>(
            a.texture_stride, (frames.size() + a.texture_max_views - 1) / static_cast<std::size_t>(a.texture_max_views));
        std::optional<cloud::TextureView> block_best;
        double block_sharpness = -1;
        for (std::size_t fi = 0; fi < frames.size(); ++fi) {
          const auto& f = frames[fi];
          const cv::Mat depth = cloud::ReadDepthFrame(f.depth, a.depth_scale);
          const cv::Mat color = f.color.empty() ? cv::Mat() : ReadImage(f.color, 1);
          if (!color.empty()) RequireSameSize(depth, color, f.color.string());
          PinholeCamera cam;
          if (!a.intrinsics.empty()) {
            cam = ParseIntrinsics(a.intrinsics, depth.size());
          } else if (!a.calib.empty()) {
            const StereoCalibration calib = LoadStereoCalibration(a.calib);
            RequireCalibratedSize(calib, a.calib, depth, f.depth.string());
            cam = PinholeCamera::FromK(calib.K1, depth.size());
          } else {
            throw OptionsError("--depth needs --intrinsics or --calib");
          }
          const Eigen::Isometry3d pose = f.world_from_camera.value_or(Eigen::Isometry3d::Identity());
          centre_sum += pose.translation();
          if (!a.mask.empty() && mask.size() != depth.size()) {
            throw InputError(a.mask, fmt::format("is {}x{}, but the depth frame {} is {}x{}", mask.cols, mask.rows,
                                                 f.depth.string(), depth.cols, depth.rows));
          }
          if (!pose.matrix().allFinite() || pose.translation().cwiseAbs().maxCoeff() > 1e9) {
            throw InputError(a.poses, fmt::format("the pose of {} is not finite (or beyond 1e9 m)", f.depth.string()));
          }
          result.Append(OnInput(f.depth.string(), "", [&] { return cloud::DepthToCloud(depth, color, cam, a.backproject, mask, pose); }));
          const cv::Mat bgr = AsBgr(color);  // once: the TSDF, the maps and the texture views share it
          if (volume) {
            OnInput(f.depth.string(), Step("--tsdf-voxel", a.tsdf.voxel_size), [&] { volume->Integrate(depth, bgr, cam, pose, mask); });
          }
          if (maps) {
            OnInput(f.depth.string(),
                    fmt::format("--local-voxel {} / --global-voxel {}", a.maps.local.voxel_size, a.maps.global.voxel_size),
                    [&] { maps->AddFrame(depth, bgr, cam, pose, mask); });
          }
          if (a.texture && !color.empty()) {
            const double sharpness = Sharpness(bgr);
            if (sharpness > block_sharpness) {
              block_best = cloud::TextureView{bgr, depth, mask, cam, pose};
              block_sharpness = sharpness;
            }
          }
          if (a.texture && ((fi + 1) % stride == 0 || fi + 1 == frames.size()) && block_best) {
            views.push_back(std::move(*block_best));
            block_best.reset();
            block_sharpness = -1;
          }
          progress.Advance();
        }
        viewpoint = (centre_sum / static_cast<double>(frames.size())).cast<float>();
        if (a.texture) {
          if (views.empty()) throw InputError(a.rgb_dir, "no colour frame matches a depth frame: nothing to texture from");
          spdlog::info("{} texture view(s): the sharpest colour frame of every {} frames", views.size(), stride);
        }
      } else {
        throw OptionsError("give --depth DIR or --disparity FILE");
      }
      if (result.empty()) throw InputError(a.disparity.empty() ? a.depth_dir : a.disparity, "no valid depth: the cloud is empty");
      if (a.voxel > 0) result = OnInput(source, Step("--voxel", a.voxel), [&] { return cloud::VoxelDownsample(result, {a.voxel}); });
      if (a.normals_radius > 0) {
        cloud::NormalOptions no;
        no.radius = a.normals_radius;
        no.orient_towards = viewpoint;
        result.normals = OnInput(source, Step("--normals", a.normals_radius), [&] { return cloud::EstimateNormals(result, no); });
      }
      WriteCloud(a.output, result, a.ascii, viewpoint.cast<double>());
      if (maps) {
        const cloud::MapStats st = maps->stats();
        spdlog::info("local/global maps: {} frames, {} keyframes, {} local voxels, {} global voxels, {:.1f} MiB, {} voxels "
                     "removed as seen through, {:.2f} ms per frame",
                     st.frames, st.keyframes, st.local_voxels, st.global_voxels, st.memory_bytes / 1048576.0, st.removed_free,
                     1e3 * st.seconds.total() / std::max<std::size_t>(st.frames, 1));
        if (!a.local_map.empty()) WriteCloud(a.local_map, maps->local().ToPointCloud(), a.ascii, viewpoint.cast<double>());
        if (!a.global_map.empty()) WriteCloud(a.global_map, maps->global().ToPointCloud(), a.ascii, viewpoint.cast<double>());
      }
      auto write_mesh = [&](const cloud::TriangleMesh& mesh) {
        if (a.texture) {
          WriteTexturedMesh(a.mesh, mesh, views, a.atlas, a.ascii, a.draco);
        } else {
          WriteMesh(a.mesh, mesh, a.ascii, a.draco);
        }
      };
      if (volume) write_mesh(volume->ExtractMesh());
      if (!a.mesh.empty() && a.mesh_method == "poisson") {
        cloud::PoissonOptions po = a.poisson;
        po.sensor_position = viewpoint;  // the (mean) camera centre orients estimated normals
        write_mesh(OnInput(source, "--mesh-method poisson", [&] { return RunPoisson(result, po); }));
      }
    });
  }
  // filter
  {
    struct Args {
      std::string input, output;
      double voxel = 0, radius = 0, normals_radius = 0;
      int min_neighbours = 16, max_nn = 30;
      bool ascii = false;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("filter", "Voxel-grid downsampling, radius outlier removal and normals for a PLY/PCD cloud");
    cmd->add_option("input", args->input, "Input cloud (.ply or .pcd)")->required();
    cmd->add_option("-o,--output", args->output, "Output cloud (.ply, .pcd, or .glb points)")->required();
    cmd->add_option("--voxel", args->voxel, "Voxel size (cloud units; 0 = off); applied first");
    cmd->add_option("--radius", args->radius, "Radius outlier removal: search radius (0 = off)");
    cmd->add_option("--min-neighbours", args->min_neighbours, "Radius outlier removal: keep points with more than N points (themselves included) within --radius")->capture_default_str();
    cmd->add_option("--normals", args->normals_radius, "Estimate normals within this radius (0 = off); applied last");
    cmd->add_option("--max-nn", args->max_nn, "Normals: at most this many nearest neighbours")->capture_default_str();
    cmd->add_flag("--ascii", args->ascii, "Write ASCII PLY / PCD instead of binary");
    cmd->callback([args] {
      const Args& a = *args;
      FlagChecks()
          .NonNegative("--voxel", a.voxel, " (0 = off)")
          .NonNegative("--radius", a.radius, " (0 = off)")
          .NonNegative("--normals", a.normals_radius, " (0 = off)")
          .IntRange("--min-neighbours", a.min_neighbours, 0, 1 << 30)
          .IntRange("--max-nn", a.max_nn, 3, 1 << 20)
          .ThrowIfAny();
      cloud::FormatFromExtension(a.output, {cloud::FileFormat::kPly, cloud::FileFormat::kPcd, cloud::FileFormat::kGlb});
      cloud::PointCloud c = cloud::ReadCloudFile(a.input);
      spdlog::info("read {} ({} points)", a.input, c.size());
      if (a.voxel > 0) {
        c = OnInput(a.input, Step("--voxel", a.voxel), [&] { return cloud::VoxelDownsample(c, {a.voxel}); });
        spdlog::info("voxel {}: {} points", a.voxel, c.size());
      }
      if (a.radius > 0) {
        c = OnInput(a.input, Step("--radius", a.radius), [&] { return cloud::RemoveRadiusOutliers(c, {a.radius, a.min_neighbours}); });
        spdlog::info("radius outliers ({}, {}): {} points kept", a.min_neighbours, a.radius, c.size());
      }
      if (a.normals_radius > 0) {
        cloud::NormalOptions no;
        no.radius = a.normals_radius;
        no.max_neighbours = a.max_nn;
        c.normals = OnInput(a.input, Step("--normals", a.normals_radius), [&] { return cloud::EstimateNormals(c, no); });
      }
      WriteCloud(a.output, c, a.ascii);
    });
  }
  // mesh
  {
    struct Args {
      std::string input, output, method = "poisson", sensor;
      bool ascii = false, draco = false;
      cloud::PoissonOptions poisson;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("mesh", "Surface mesh of a point cloud (Poisson) -> .ply or .glb");
    cmd->add_option("input", args->input, "Input cloud (.ply or .pcd); its normals are used when it has them")->required();
    cmd->add_option("-o,--output", args->output, "Output mesh (.ply or .glb)")->required();
    cmd->add_option("--method", args->method, "Surface reconstruction method")
        ->check(CLI::IsMember({"poisson"}))
        ->capture_default_str();
    AddPoissonOptions(cmd, args->poisson, "");
    cmd->add_flag("--estimate-normals", args->poisson.estimate_normals,
                  "Re-estimate the normals even when the cloud has some (e.g. unoriented ones)");
    cmd->add_option("--normals-radius", args->poisson.normal_radius,
                    "Radius of the normal estimation (0 = 4 x the median point spacing)")
        ->capture_default_str();
    cmd->add_option("--sensor", args->sensor,
                    "x,y,z of the sensor: estimated normals point towards it (default: consistent tangent planes, "
                    "flipped to point away from the centroid)");
    cmd->add_flag("--draco", args->draco, "Compress the .glb with Draco (KHR_draco_mesh_compression)");
    cmd->add_flag("--ascii", args->ascii, "Write ASCII PLY instead of binary");
    cmd->callback([args] {
      const Args& a = *args;
      const auto format = cloud::FormatFromExtension(a.output, {cloud::FileFormat::kGlb, cloud::FileFormat::kPly});
      if (a.draco && format != cloud::FileFormat::kGlb) throw OptionsError("--draco needs a .glb output");
      cloud::PoissonOptions po = a.poisson;
      if (!a.sensor.empty()) po.sensor_position = ParseVector3(a.sensor, "--sensor");
      FlagChecks checks;
      CheckPoissonFlags(checks, po, "");
      checks.NonNegative("--normals-radius", po.normal_radius, " (0 = automatic)").ThrowIfAny();
      po.Check();
      const cloud::PointCloud c = cloud::ReadCloudFile(a.input);
      spdlog::info("read {} ({} points{}{})", a.input, c.size(), c.HasColors() ? ", colours" : "",
                   c.HasNormals() ? ", normals" : "");
      WriteMesh(a.output, OnInput(a.input, "", [&] { return RunPoisson(c, po); }), a.ascii, a.draco);
    });
  }
  // measure
  {
    struct Args {
      std::string pairs, cloud, disparity, calib, left, right, board = "9x6", output;
      double snap = 0.01, square = 0.025;
      int window = 2, max_span = 8;
      bool rectify = false;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("measure", "Lengths between point pairs (CSV) or chessboard corner spans vs true lengths");
    cmd->add_option("--pairs", args->pairs, "CSV 'label,x1,y1,z1,x2,y2,z2,true' (3D) or 'label,u1,v1,u2,v2,true' (left-image pixels)");
    cmd->add_option("--cloud", args->cloud, "Snap 3D ends to this cloud (.ply or .pcd): centroid of its points within --snap");
    cmd->add_option("--snap", args->snap, "Snap radius (cloud units)")->capture_default_str();
    cmd->add_option("--disparity", args->disparity, "Disparity map of the rectified left image (pixel pairs, or chessboard corners)");
    cmd->add_option("--calib", args->calib, "Calibration with rectification (its Q reprojects disparities)");
    cmd->add_option("--window", args->window, "Half size of the window whose median disparity is used per pixel")->capture_default_str();
    cmd->add_option("--chessboard-left", args->left, "Chessboard image (left view): measure spans between its inner corners");
    cmd->add_option("--chessboard-right", args->right, "Right view of the same board: corners triangulated (instead of --disparity)");
    cmd->add_option("--board", args->board, "Inner corners COLSxROWS")->capture_default_str();
    cmd->add_option("--square", args->square, "Square size (calibration units)")->capture_default_str();
    cmd->add_option("--max-span", args->max_span, "Longest span in squares")->capture_default_str();
    cmd->add_flag("--rectify", args->rectify, "The chessboard images are raw: undistort and rectify them with --calib first");
    cmd->add_option("-o,--output", args->output, "Report CSV (default: print to stdout)");
    cmd->callback([args] {
      const Args& a = *args;
      FlagChecks()
          .Positive("--snap", a.snap)
          .Positive("--square", a.square)
          .IntRange("--window", a.window, 0, 1000)
          .IntRange("--max-span", a.max_span, 1, 1000)
          .ThrowIfAny();
      std::vector<cloud::LengthPair> pairs;
      if (!a.left.empty()) {
        if (a.calib.empty()) throw OptionsError("--chessboard-left needs --calib");
        if (a.disparity.empty() && a.right.empty()) {
          throw OptionsError("--chessboard-left needs --disparity or --chessboard-right");
        }
        const calib::BoardSpec board = calib::ParseBoardSpec(a.board, a.square);
        cloud::ChessboardMeasureOptions mo;
        mo.cols = board.inner_corners.width;
        mo.rows = board.inner_corners.height;
        mo.square = a.square;
        mo.max_span = a.max_span;
        mo.rectify = a.rectify;
        mo.window = a.window;
        const StereoCalibration calib = LoadStereoCalibration(a.calib);
        if (!calib.HasRectification() || calib.Q.empty()) throw InputError(a.calib, "has no rectification (Q)");
        // Corners are found by the calibration module's detector; cloud::ChessboardSpanPairs maps
        // them into rectified coordinates (--rectify), triangulates them and builds the spans.
        auto detect = [&](const std::string& path) {
          const auto found = calib::DetectChessboard(ReadImage(path, 0), board);
          if (!found) throw InputError(path, fmt::format("no {} chessboard found", a.board));
          return *found;
        };
        const std::vector<cv::Point2f> left = detect(a.left);
        if (!a.disparity.empty()) {
          const cv::Mat disparity = ReadDisparity(a.disparity);
          RequireCalibratedSize(calib, a.calib, disparity, a.disparity);
          pairs = cloud::ChessboardSpanPairs(left, nullptr, &disparity, calib, mo);
        } else {
          const std::vector<cv::Point2f> right = detect(a.right);
          pairs = cloud::ChessboardSpanPairs(left, &right, nullptr, calib, mo);
        }
      } else if (!a.pairs.empty()) {
        cloud::LengthPairs lp = cloud::ReadLengthPairsCsv(a.pairs);
        pairs = lp.pairs;
        if (lp.pixels) {
          if (a.disparity.empty() || a.calib.empty()) throw OptionsError("pixel pairs need --disparity and --calib");
          const StereoCalibration calib = LoadStereoCalibration(a.calib);
          if (calib.Q.empty()) throw InputError(a.calib, "has no rectification (Q)");
          const cv::Mat disparity = ReadDisparity(a.disparity);
          RequireCalibratedSize(calib, a.calib, disparity, a.disparity);
          pairs = cloud::PixelPairsTo3D(pairs, disparity, calib.Q, a.window);
        }
      } else {
        throw OptionsError("give --pairs CSV or --chessboard-left IMAGE");
      }
      cloud::PointCloud cloud;
      if (!a.cloud.empty()) cloud = cloud::ReadCloudFile(a.cloud);
      const auto rows = a.cloud.empty() ? cloud::MeasureLengths(pairs, nullptr, a.snap)
                                        : OnInput(a.cloud, Step("--snap", a.snap),
                                                  [&] { return cloud::MeasureLengths(pairs, &cloud, a.snap); });
      const auto summary = cloud::Summarise(rows);
      const std::string report = cloud::FormatLengthReport(rows, summary);
      if (a.output.empty()) {
        std::fputs(report.c_str(), stdout);
      } else {
        WriteFileAtomically(a.output, report);
      }
      spdlog::info("{} lengths: mean deviation {:+.4f}, mean |deviation| {:.4f} ({:.2f} %), max {:.4f}, std {:.4f}",
                   summary.count, summary.mean, summary.mean_abs, summary.mean_abs_percent, summary.max_abs, summary.std);
    });
  }
}

}  // namespace vitrine::app
