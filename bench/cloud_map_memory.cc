// Bounded memory of the local/global maps: feeds the 16 TUM fr3/long_office_household
// frames (ground-truth poses) over and over, as a camera filming the same room for a
// long time, and prints map size and memory every so often. Memory must stay flat
// once the room has been seen; it grows with the volume observed, not with frames.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <chrono>

#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/core/image_io.h"

int main(int argc, char** argv) {
  using namespace vitrine;
  CLI::App app{"Local/global map memory over thousands of frames of the same room"};
  std::string data = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/slam/tum_fr3_long_office_household";
  int frames_total = 1000, every = 100, stride = 2;
  app.add_option("--data", data, "TUM sequence folder")->capture_default_str();
  app.add_option("--frames", frames_total, "Frames to feed (the 16 frames cycled)")->capture_default_str();
  app.add_option("--every", every, "Print a row every n frames")->capture_default_str();
  app.add_option("--stride", stride, "Pixel stride of the back-projection")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  PinholeCamera cam;
  cam.fx = 535.4;
  cam.fy = 539.2;
  cam.cx = 320.1;
  cam.cy = 247.6;
  cam.width = 640;
  cam.height = 480;
  const Trajectory gt = ReadTumTrajectory(data + "/groundtruth.txt");
  const auto frames = cloud::ListRgbdFrames(data + "/depth", data + "/rgb", &gt);
  std::vector<cv::Mat> depth, color;
  for (const auto& f : frames) {
    depth.push_back(cloud::ReadDepthFrame(f.depth));
    color.push_back(ReadImage(f.color, 1));
  }
  cloud::LocalGlobalMapOptions opt;
  opt.stride = stride;
  cloud::LocalGlobalMap map(opt);
  fmt::print("| frames | local voxels (1 cm) | global voxels (5 cm) | map memory | removed as free | ms/frame |\n");
  fmt::print("|---:|---:|---:|---:|---:|---:|\n");
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < frames_total; ++i) {
    const std::size_t k = i % frames.size();
    map.AddFrame(depth[k], color[k], cam, *frames[k].world_from_camera);
    if ((i + 1) % every == 0) {
      const auto t1 = std::chrono::steady_clock::now();
      const auto s = map.stats();
      fmt::print("| {} | {} | {} | {:.1f} MiB | {} | {:.1f} |\n", i + 1, s.local_voxels, s.global_voxels,
                 s.memory_bytes / 1048576.0, s.removed_free, std::chrono::duration<double, std::milli>(t1 - t0).count() / every);
      t0 = t1;
    }
  }
  return 0;
}
