// Filters and TSDF fusion: ours vs Open3D 0.16 on the same data, in one process.
//
// Data: the first 16 RGB-D frames of a TUM sequence (default fr3/long_office_household;
// --data .../tum_fr1_rpy for fr1/rpy), back-projected with their ground-truth poses
// (every pixel with depth, ~4 M coloured points); the camera comes from the folder's
// meta.json (cloud_bench_data.h).
// Each operation runs alternately (Open3D, ours, Open3D, ours, ...) and the table
// shows medians of wall and CPU (user+sys, all threads) time, the wall-time ratio
// and whether the results agree.
#include <fmt/format.h>
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstring>
#include <functional>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <open3d/camera/PinholeCameraIntrinsic.h>
#include <open3d/geometry/Image.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/RGBDImage.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/pipelines/integration/ScalableTSDFVolume.h>
#include <open3d/utility/Logging.h>

#include "cloud_bench_data.h"
#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/filters.h"
#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/core/image_io.h"

namespace {

using namespace vitrine;
using Clock = std::chrono::steady_clock;

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6;
}

struct Timing {
  std::vector<double> wall, cpu;
  double MedianWall() const { return Median(wall); }
  double MedianCpu() const { return Median(cpu); }
  static double Median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
  }
};

void Measure(Timing& t, const std::function<void()>& fn) {
  const double c0 = CpuSeconds();
  const auto w0 = Clock::now();
  fn();
  t.wall.push_back(std::chrono::duration<double>(Clock::now() - w0).count());
  t.cpu.push_back(CpuSeconds() - c0);
}

struct Row {
  explicit Row(std::string w) : what(std::move(w)) {}
  std::string what;
  Timing theirs, ours;
  std::string agreement;
  double divide = 1;  // e.g. per-frame figures
};

open3d::geometry::PointCloud ToOpen3D(const cloud::PointCloud& c) {
  open3d::geometry::PointCloud o;
  o.points_.reserve(c.size());
  for (const auto& p : c.points) o.points_.push_back(p.cast<double>());
  for (const auto& k : c.colors) o.colors_.emplace_back(k.r / 255.0, k.g / 255.0, k.b / 255.0);
  return o;
}

std::shared_ptr<open3d::geometry::Image> ToOpen3DImage(const cv::Mat& m) {
  auto img = std::make_shared<open3d::geometry::Image>();
  img->Prepare(m.cols, m.rows, m.channels(), static_cast<int>(m.elemSize1()));
  cv::Mat cont = m.isContinuous() ? m : m.clone();
  std::memcpy(img->data_.data(), cont.data, img->data_.size());
  return img;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Point cloud filters and TSDF fusion: vitrine vs Open3D 0.16"};
  std::string data = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/slam/tum_fr3_long_office_household";
  int reps = 3, slow_reps = 1, max_frames = 16;
  bool skip_tsdf = false, ours_only = false;
  app.add_option("--data", data, "TUM sequence folder (rgb/, depth/, groundtruth.txt)")->capture_default_str();
  app.add_option("--frames", max_frames, "Use the first n frames of the sequence (<= 0: all)")->capture_default_str();
  app.add_option("--reps", reps, "Alternating repetitions of the fast operations")->capture_default_str();
  app.add_option("--slow-reps", slow_reps, "Repetitions of the operations where Open3D takes seconds")->capture_default_str();
  app.add_flag("--skip-tsdf", skip_tsdf, "Only the point filters");
  app.add_flag("--ours-only", ours_only, "Skip the Open3D calls (quick check of our timings)");
  CLI11_PARSE(app, argc, argv);
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);

  const bench::TumSequence seq = bench::LoadTumSequence(data, max_frames);
  const PinholeCamera& cam = seq.camera;
  const auto& frames = seq.frames;
  fmt::print("{}\n", bench::Describe(seq));
  std::vector<cv::Mat> depths, colors, raw_depths;
  cloud::PointCloud all;
  cloud::BackprojectOptions bp;
  bp.min_depth = 0.0;
  bp.max_depth = 100;
  double backproject_s = 0;
  for (const auto& f : frames) {
    raw_depths.push_back(ReadImage(f.depth, -1));
    depths.push_back(cloud::ReadDepthFrame(f.depth, seq.depth_scale));
    colors.push_back(ReadImage(f.color, 1));
    const auto t0 = Clock::now();
    all.Append(cloud::DepthToCloud(depths.back(), colors.back(), cam, bp, {}, *f.world_from_camera));
    backproject_s += std::chrono::duration<double>(Clock::now() - t0).count();
  }
  fmt::print("data: {} frames, {} points (back-projection {:.1f} ms/frame), {} threads\n", frames.size(), all.size(),
             1e3 * backproject_s / frames.size(), std::thread::hardware_concurrency());

  std::vector<Row> rows;
  const auto o3d_all = ToOpen3D(all);
  // Voxel grid 0.01 m.
  Row voxel("VoxelDownSample 0.01 m");
  std::shared_ptr<open3d::geometry::PointCloud> o3d_voxel;
  cloud::PointCloud our_voxel;
  for (int r = 0; r < reps; ++r) {
    if (!ours_only || r == 0) Measure(voxel.theirs, [&] { o3d_voxel = o3d_all.VoxelDownSample(ours_only ? 1.0 : 0.01); });
    Measure(voxel.ours, [&] { our_voxel = cloud::VoxelDownsample(all, {0.01}); });
  }
  voxel.agreement = fmt::format("{} vs {} voxels", o3d_voxel->points_.size(), our_voxel.size());
  rows.push_back(voxel);

  // Radius outliers (16, 0.05) on our voxelised cloud (same points for both).
  const auto o3d_vox_in = ToOpen3D(our_voxel);
  Row radius("RemoveRadiusOutliers 16, 0.05 m");
  std::vector<std::size_t> o3d_kept;
  std::vector<std::uint32_t> our_kept;
  for (int r = 0; r < slow_reps; ++r) {
    if (!ours_only) Measure(radius.theirs, [&] { o3d_kept = std::get<1>(o3d_vox_in.RemoveRadiusOutliers(16, 0.05)); });
    Measure(radius.ours, [&] { our_kept = cloud::RadiusOutlierInliers(our_voxel, {0.05, 16}); });
  }
  const bool same_kept = o3d_kept.size() == our_kept.size() && std::equal(our_kept.begin(), our_kept.end(), o3d_kept.begin());
  radius.agreement = fmt::format("{} kept of {}, {}", our_kept.size(), our_voxel.size(), same_kept ? "identical set" : "DIFFERENT SET");
  rows.push_back(radius);

  // Normals hybrid (0.05, 30).
  Row normals("EstimateNormals hybrid 0.05 m/30");
  std::vector<Eigen::Vector3f> our_normals;
  auto o3d_n = o3d_vox_in;
  for (int r = 0; r < slow_reps; ++r) {
    o3d_n.normals_.clear();
    if (!ours_only) Measure(normals.theirs, [&] { o3d_n.EstimateNormals(open3d::geometry::KDTreeSearchParamHybrid(0.05, 30)); });
    Measure(normals.ours, [&] { our_normals = cloud::EstimateNormals(our_voxel, {}); });
  }
  std::size_t agree = 0;
  for (std::size_t i = 0; i < our_normals.size(); ++i) {
    if (i < o3d_n.normals_.size()) agree += std::abs(our_normals[i].cast<double>().dot(o3d_n.normals_[i])) > 0.999;
  }
  normals.agreement = fmt::format("{:.2f} % within 2.6 deg", 100.0 * agree / std::max<std::size_t>(1, our_normals.size()));
  rows.push_back(normals);

  if (!skip_tsdf) {
    // TSDF fusion at 1 cm, truncation 4 cm, depth <= 4 m; per-frame figures.
    Row integrate("TSDF integrate 1 cm (per frame)");
    integrate.divide = static_cast<double>(frames.size());
    Row extract("TSDF mesh extraction");
    if (ours_only) slow_reps = std::max(slow_reps, 1);
    open3d::camera::PinholeCameraIntrinsic intr(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy);
    std::vector<std::shared_ptr<open3d::geometry::RGBDImage>> rgbd;
    for (std::size_t i = 0; i < frames.size(); ++i) {
      cv::Mat rgb;
      cv::cvtColor(colors[i], rgb, cv::COLOR_BGR2RGB);
      rgbd.push_back(open3d::geometry::RGBDImage::CreateFromColorAndDepth(*ToOpen3DImage(rgb), *ToOpen3DImage(raw_depths[i]),
                                                                         seq.depth_scale, 4.0, false));
    }
    std::size_t o3d_tris = 0, our_tris = 0, our_blocks = 0;
    for (int r = 0; r < slow_reps; ++r) {
      open3d::pipelines::integration::ScalableTSDFVolume o3d_volume(0.01, 0.04,
                                                                     open3d::pipelines::integration::TSDFVolumeColorType::RGB8);
      if (!ours_only) Measure(integrate.theirs, [&] {
        for (std::size_t i = 0; i < frames.size(); ++i) {
          o3d_volume.Integrate(*rgbd[i], intr, frames[i].world_from_camera->inverse().matrix());
        }
      });
      if (!ours_only) Measure(extract.theirs, [&] { o3d_tris = o3d_volume.ExtractTriangleMesh()->triangles_.size(); });
      cloud::TsdfOptions to;
      to.max_depth = 4.0;
      cloud::TsdfVolume volume(to);
      Measure(integrate.ours, [&] {
        for (std::size_t i = 0; i < frames.size(); ++i) volume.Integrate(depths[i], colors[i], cam, *frames[i].world_from_camera);
      });
      Measure(extract.ours, [&] { our_tris = volume.ExtractMesh().triangles.size(); });
      our_blocks = volume.block_count();
    }
    integrate.agreement = fmt::format("{} blocks of 8^3", our_blocks);
    extract.agreement = fmt::format("{} vs {} triangles", o3d_tris, our_tris);
    rows.push_back(integrate);
    rows.push_back(extract);
  }

  fmt::print("\n| operation | Open3D wall | Open3D CPU | ours wall | ours CPU | speed-up (wall) | result |\n");
  fmt::print("|---|---:|---:|---:|---:|---:|---|\n");
  for (const Row& r : rows) {
    const double tw = r.theirs.MedianWall() / r.divide, ow = r.ours.MedianWall() / r.divide;
    fmt::print("| {} | {:.1f} ms | {:.1f} ms | {:.1f} ms | {:.1f} ms | {:.1f}x | {} |\n", r.what, 1e3 * tw,
               1e3 * r.theirs.MedianCpu() / r.divide, 1e3 * ow, 1e3 * r.ours.MedianCpu() / r.divide, tw / ow, r.agreement);
  }
  return (same_kept || ours_only) ? 0 : 1;
}
