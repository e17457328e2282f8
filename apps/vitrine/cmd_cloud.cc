// `vitrine reconstruct`, `vitrine filter`, `vitrine measure`: dense point clouds and meshes.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include <optional>

#include "commands.h"
#include "vitrine/calib/chessboard.h"
#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/filters.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/measure.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/stereo_calibration.h"

namespace vitrine::app {
namespace {

PinholeCamera ParseIntrinsics(const std::string& text, cv::Size size) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      v.push_back(std::stod(item));
    } catch (...) {
      throw OptionsError(fmt::format("--intrinsics: '{}' is not a number", item));
    }
  }
  if (v.size() != 4) throw OptionsError("--intrinsics needs fx,fy,cx,cy");
  PinholeCamera cam;
  cam.fx = v[0];
  cam.fy = v[1];
  cam.cx = v[2];
  cam.cy = v[3];
  cam.width = size.width;
  cam.height = size.height;
  return cam;
}

void WriteMesh(const std::string& path, cloud::TriangleMesh mesh, bool ascii) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (ext == ".glb") {
    cloud::WriteGlb(path, mesh);
  } else if (ext == ".ply") {
    cloud::WritePly(path, mesh, !ascii);
  } else {
    throw OptionsError(fmt::format("--mesh {}: use a .glb or .ply file name", path));
  }
  spdlog::info("wrote {} ({} vertices, {} triangles)", path, mesh.vertices.size(), mesh.triangles.size());
}

cv::Mat AsBgr(const cv::Mat& image) {
  if (image.empty() || image.type() == CV_8UC3) return image;
  cv::Mat out;
  if (image.channels() == 1) cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else if (image.channels() == 4) cv::cvtColor(image, out, cv::COLOR_BGRA2BGR);
  else throw InputError("colour image", "must be grey, BGR or BGRA");
  return out;
}

void WriteCloud(const std::string& path, const cloud::PointCloud& cloud, bool ascii) {
  cloud::WritePly(path, cloud, !ascii);
  spdlog::info("wrote {} ({} points{}{})", path, cloud.size(), cloud.HasColors() ? ", colours" : "",
               cloud.HasNormals() ? ", normals" : "");
}

}  // namespace

void RegisterCloudCommands(CLI::App& app) {
  // reconstruct
  {
    struct Args {
      std::string depth_dir, rgb_dir, disparity, left, calib, intrinsics, poses, mask, output = "cloud.ply", mesh;
      double depth_scale = 5000.0, voxel = 0, normals_radius = 0;
      bool ascii = false;
      cloud::BackprojectOptions backproject;
      cloud::RgbdFrameOptions frames;
      cloud::TsdfOptions tsdf;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("reconstruct", "Depth frames or a disparity map (+ calibration, poses) -> coloured point cloud (PLY)");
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
    cmd->add_option("--normals", args->normals_radius, "Estimate normals within this radius (m; 0 = off), oriented to the cameras");
    cmd->add_option("-o,--output", args->output, "Output cloud (.ply)")->capture_default_str();
    cmd->add_option("--mesh", args->mesh, "Also fuse the depth into a TSDF and write its marching-cubes mesh (.glb or .ply)");
    cmd->add_option("--tsdf-voxel", args->tsdf.voxel_size, "TSDF voxel size (m)")->capture_default_str();
    cmd->add_option("--tsdf-trunc", args->tsdf.truncation, "TSDF truncation distance (m)")->capture_default_str();
    cmd->add_flag("--ascii", args->ascii, "Write ASCII PLY instead of binary");
    cmd->callback([args] {
      const Args& a = *args;
      cloud::PointCloud result;
      std::unique_ptr<cloud::TsdfVolume> volume;
      if (!a.mesh.empty()) {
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
        const cv::Mat left = a.left.empty() ? cv::Mat() : ReadImage(a.left, 1);
        PinholeCamera cam;
        if (calib.HasRectification() && !calib.Q.empty()) {
          result = cloud::DisparityToCloud(disparity, left, calib.Q, a.backproject, mask);
          cam = PinholeCamera::FromK(calib.P1.colRange(0, 3), disparity.size());
        } else {
          cam = PinholeCamera::FromK(calib.K1, disparity.size());
          result = cloud::DepthToCloud(cloud::DisparityToDepth(disparity, cam.fx, calib.BaselineLength()), left, cam,
                                       a.backproject, mask);
        }
        if (volume) {
          volume->Integrate(cloud::DisparityToDepth(disparity, cam.fx, calib.BaselineLength()), AsBgr(left), cam,
                            Eigen::Isometry3d::Identity(), mask);
        }
      } else if (!a.depth_dir.empty()) {
        Trajectory trajectory;
        if (!a.poses.empty()) trajectory = ReadTumTrajectory(a.poses);
        const auto frames = cloud::ListRgbdFrames(a.depth_dir, a.rgb_dir, a.poses.empty() ? nullptr : &trajectory, a.frames);
        Progress progress("back-projecting", frames.size());
        Eigen::Vector3d centre_sum = Eigen::Vector3d::Zero();
        for (const auto& f : frames) {
          const cv::Mat depth = cloud::ReadDepthFrame(f.depth, a.depth_scale);
          const cv::Mat color = f.color.empty() ? cv::Mat() : ReadImage(f.color, 1);
          if (!color.empty()) RequireSameSize(depth, color, f.color.string());
          PinholeCamera cam;
          if (!a.intrinsics.empty()) {
            cam = ParseIntrinsics(a.intrinsics, depth.size());
          } else if (!a.calib.empty()) {
            const StereoCalibration calib = LoadStereoCalibration(a.calib);
            cam = PinholeCamera::FromK(calib.K1, depth.size());
          } else {
            throw OptionsError("--depth needs --intrinsics or --calib");
          }
          const Eigen::Isometry3d pose = f.world_from_camera.value_or(Eigen::Isometry3d::Identity());
          centre_sum += pose.translation();
          result.Append(cloud::DepthToCloud(depth, color, cam, a.backproject, mask, pose));
          if (volume) volume->Integrate(depth, AsBgr(color), cam, pose, mask);
          progress.Advance();
        }
        viewpoint = (centre_sum / static_cast<double>(frames.size())).cast<float>();
      } else {
        throw OptionsError("give --depth DIR or --disparity FILE");
      }
      if (result.empty()) throw InputError(a.disparity.empty() ? a.depth_dir : a.disparity, "no valid depth: the cloud is empty");
      if (a.voxel > 0) result = cloud::VoxelDownsample(result, {a.voxel});
      if (a.normals_radius > 0) {
        cloud::NormalOptions no;
        no.radius = a.normals_radius;
        no.orient_towards = viewpoint;
        result.normals = cloud::EstimateNormals(result, no);
      }
      WriteCloud(a.output, result, a.ascii);
      if (volume) WriteMesh(a.mesh, volume->ExtractMesh(), a.ascii);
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
    CLI::App* cmd = app.add_subcommand("filter", "Voxel-grid downsampling, radius outlier removal and normals for a PLY cloud");
    cmd->add_option("input", args->input, "Input cloud (.ply)")->required();
    cmd->add_option("-o,--output", args->output, "Output cloud (.ply)")->required();
    cmd->add_option("--voxel", args->voxel, "Voxel size (cloud units; 0 = off); applied first");
    cmd->add_option("--radius", args->radius, "Radius outlier removal: search radius (0 = off)");
    cmd->add_option("--min-neighbours", args->min_neighbours, "Radius outlier removal: keep points with more than N points (themselves included) within --radius")->capture_default_str();
    cmd->add_option("--normals", args->normals_radius, "Estimate normals within this radius (0 = off); applied last");
    cmd->add_option("--max-nn", args->max_nn, "Normals: at most this many nearest neighbours")->capture_default_str();
    cmd->add_flag("--ascii", args->ascii, "Write ASCII PLY instead of binary");
    cmd->callback([args] {
      const Args& a = *args;
      cloud::PointCloud c = cloud::ReadPly(a.input);
      spdlog::info("read {} ({} points)", a.input, c.size());
      if (a.voxel > 0) {
        c = cloud::VoxelDownsample(c, {a.voxel});
        spdlog::info("voxel {}: {} points", a.voxel, c.size());
      }
      if (a.radius > 0) {
        c = cloud::RemoveRadiusOutliers(c, {a.radius, a.min_neighbours});
        spdlog::info("radius outliers ({}, {}): {} points kept", a.min_neighbours, a.radius, c.size());
      }
      if (a.normals_radius > 0) {
        cloud::NormalOptions no;
        no.radius = a.normals_radius;
        no.max_neighbours = a.max_nn;
        c.normals = cloud::EstimateNormals(c, no);
      }
      WriteCloud(a.output, c, a.ascii);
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
    cmd->add_option("--cloud", args->cloud, "Snap 3D ends to this cloud (.ply): centroid of its points within --snap");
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
      std::vector<cloud::LengthPair> pairs;
      if (!a.left.empty()) {
        if (a.calib.empty()) throw OptionsError("--chessboard-left needs --calib");
        int cols = 0, rows = 0;
        if (std::sscanf(a.board.c_str(), "%dx%d", &cols, &rows) != 2 || cols < 2 || rows < 2) {
          throw OptionsError("--board must be COLSxROWS, e.g. 9x6");
        }
        const StereoCalibration calib = LoadStereoCalibration(a.calib);
        if (!calib.HasRectification() || calib.Q.empty()) throw InputError(a.calib, "has no rectification (Q)");
        // Corners are found in the raw images (rectification crops boards at the border)
        // by the calibration module's detector, then mapped into rectified coordinates.
        const calib::BoardSpec board = calib::ParseBoardSpec(a.board, a.square);
        auto load = [&](const std::string& path, bool right) {
          const auto found = calib::DetectChessboard(ReadImage(path, 0), board);
          if (!found) throw InputError(path, fmt::format("no {}x{} chessboard found", cols, rows));
          std::vector<cv::Point2f> corners = *found;
          if (a.rectify) {
            cv::undistortPoints(*found, corners, right ? calib.K2 : calib.K1, right ? calib.D2 : calib.D1,
                                right ? calib.R2 : calib.R1, right ? calib.P2 : calib.P1);
          }
          return corners;
        };
        const auto left = load(a.left, false);
        std::vector<Eigen::Vector3d> corners3d;
        if (!a.disparity.empty()) {
          const cv::Mat disparity = ReadDisparity(a.disparity);
          for (const auto& c : left) corners3d.push_back(cloud::PointAtPixel(disparity, calib.Q, {c.x, c.y}, a.window));
        } else if (!a.right.empty()) {
          auto right = load(a.right, true);
          // The detector may number the corners from the opposite end in one view.
          if (std::abs(left.front().y - right.front().y) > std::abs(left.front().y - right.back().y)) {
            std::reverse(right.begin(), right.end());
          }
          corners3d = cloud::TriangulateRectified(left, right, calib.Q);
        } else {
          throw OptionsError("--chessboard-left needs --disparity or --chessboard-right");
        }
        pairs = cloud::ChessboardSpans(corners3d, cols, rows, a.square, a.max_span);
      } else if (!a.pairs.empty()) {
        cloud::LengthPairs lp = cloud::ReadLengthPairsCsv(a.pairs);
        pairs = lp.pairs;
        if (lp.pixels) {
          if (a.disparity.empty() || a.calib.empty()) throw OptionsError("pixel pairs need --disparity and --calib");
          const StereoCalibration calib = LoadStereoCalibration(a.calib);
          if (calib.Q.empty()) throw InputError(a.calib, "has no rectification (Q)");
          pairs = cloud::PixelPairsTo3D(pairs, ReadDisparity(a.disparity), calib.Q, a.window);
        }
      } else {
        throw OptionsError("give --pairs CSV or --chessboard-left IMAGE");
      }
      cloud::PointCloud cloud;
      if (!a.cloud.empty()) cloud = cloud::ReadPly(a.cloud);
      const auto rows = cloud::MeasureLengths(pairs, a.cloud.empty() ? nullptr : &cloud, a.snap);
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
