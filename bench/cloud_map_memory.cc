// Bounded memory of the local/global maps: feeds the frames of a TUM sequence (16 by
// default, ground-truth poses) over and over, as a camera filming the same room for a
// long time, and prints map size, memory and the time per stage of a frame every so
// often. Memory must stay flat once the room has been seen; it grows with the volume
// observed, not with frames.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <ctime>

#include "cloud_bench_data.h"
#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/core/image_io.h"

int main(int argc, char** argv) {
  using namespace vitrine;
  CLI::App app{"Local/global map memory and per-stage time over thousands of frames of the same room"};
  std::string data = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/slam/tum_fr3_long_office_household";
  int frames_total = 1000, every = 100, stride = 2, sequence_frames = 16;
  app.add_option("--data", data, "TUM sequence folder (meta.json, rgb/, depth/, groundtruth.txt), e.g. .../slam/tum_fr1_rpy")
      ->capture_default_str();
  app.add_option("--sequence-frames", sequence_frames, "Frames of the sequence to cycle (<= 0: all)")->capture_default_str();
  app.add_option("--frames", frames_total, "Frames to feed (the sequence cycled)")->capture_default_str();
  app.add_option("--every", every, "Print a row every n frames")->capture_default_str();
  app.add_option("--stride", stride, "Pixel stride of the back-projection")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const bench::TumSequence seq = bench::LoadTumSequence(data, sequence_frames);
  fmt::print("{}\n\n", bench::Describe(seq));
  std::vector<cv::Mat> depth, color;
  for (const auto& f : seq.frames) {
    depth.push_back(cloud::ReadDepthFrame(f.depth, seq.depth_scale));
    color.push_back(ReadImage(f.color, 1));
  }
  cloud::LocalGlobalMapOptions opt;
  opt.stride = stride;
  cloud::LocalGlobalMap map(opt);
  fmt::print("| frames | local voxels (1 cm) | global voxels (5 cm) | map memory | removed as free | ms/frame | CPU ms/frame | "
             "back-project | carve local | carve global | insert local | insert global | keyframe |\n");
  fmt::print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  cloud::MapTimings last;
  double cpu_s = 0;  // process CPU time inside AddFrame (all threads)
  for (int i = 0; i < frames_total; ++i) {
    const std::size_t k = i % seq.frames.size();
    const std::clock_t c0 = std::clock();
    map.AddFrame(depth[k], color[k], seq.camera, *seq.frames[k].world_from_camera);
    cpu_s += static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    if ((i + 1) % every == 0) {
      const auto s = map.stats();
      const cloud::MapTimings& t = s.seconds;
      auto ms = [&](double now, double before) { return 1e3 * (now - before) / every; };
      fmt::print("| {} | {} | {} | {:.1f} MiB | {} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} |\n",
                 i + 1, s.local_voxels, s.global_voxels, s.memory_bytes / 1048576.0, s.removed_free, ms(t.total(), last.total()),
                 1e3 * cpu_s / every,
                 ms(t.backproject, last.backproject), ms(t.carve_local, last.carve_local),
                 ms(t.carve_global, last.carve_global), ms(t.insert_local, last.insert_local),
                 ms(t.insert_global, last.insert_global), ms(t.keyframe, last.keyframe));
      last = t;
      cpu_s = 0;
    }
  }
  return 0;
}
