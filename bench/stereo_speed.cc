// S-ELAS speed on a KITTI-size pair (1242x375, 128 disparities) next to OpenCV's
// StereoSGBM (MODE_SGBM_3WAY) measured in the same run, runs alternating.
//
//   bench_stereo_speed [--reps 7] [--threads 1,2] [--presets robotics,dense] [--data DIR]
//
// The pair is tiled from shared Middlebury scenes (cones | teddy | venus, cropped to
// 1242x375), so it has real texture, occlusions and disparities up to ~60 px.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "vitrine/core/image_io.h"
#include "vitrine/stereo/descriptor.h"
#include "vitrine/stereo/s_elas.h"

namespace {

double CpuMs() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}
double WallMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// Tiles the left/right images of several scenes side by side and crops to size.
std::pair<cv::Mat, cv::Mat> MakeKittiSizePair(const std::string& data, cv::Size size) {
  cv::Mat left(size, CV_8UC3, cv::Scalar(0, 0, 0)), right = left.clone();
  int x = 0;
  for (const char* scene : {"cones", "teddy", "venus", "tsukuba"}) {
    if (x >= size.width) break;
    const cv::Mat l = vitrine::ReadImage(data + "/stereo/" + scene + "/left.png", cv::IMREAD_COLOR);
    const cv::Mat r = vitrine::ReadImage(data + "/stereo/" + scene + "/right.png", cv::IMREAD_COLOR);
    const int w = std::min(l.cols, size.width - x), h = std::min(l.rows, size.height);
    l(cv::Rect(0, 0, w, h)).copyTo(left(cv::Rect(x, 0, w, h)));
    r(cv::Rect(0, 0, w, h)).copyTo(right(cv::Rect(x, 0, w, h)));
    x += w;
  }
  return {left, right};
}

std::vector<int> ParseList(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::stoi(item));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"S-ELAS vs OpenCV StereoSGBM (3WAY) speed on a KITTI-size pair"};
  int reps = 7, max_disp = 128;
  std::string threads_list = "1,2", presets_list = "robotics,dense", data = VITRINE_SHARED_DATA_DEFAULT;
  std::string save;
  app.add_option("--reps", reps, "Timed runs per configuration (after one warm-up)");
  app.add_option("--threads", threads_list, "Thread counts, comma separated");
  app.add_option("--presets", presets_list, "S-ELAS presets, comma separated");
  app.add_option("--max-disp", max_disp, "Disparities searched");
  app.add_option("--data", data, "Shared data folder");
  app.add_option("--save", save, "Write the robotics disparity preview here (PNG)");
  CLI11_PARSE(app, argc, argv);

  const auto [left, right] = MakeKittiSizePair(data, {1242, 375});
  cv::Mat gl, gr;
  cv::cvtColor(left, gl, cv::COLOR_BGR2GRAY);
  cv::cvtColor(right, gr, cv::COLOR_BGR2GRAY);
  const double mpix = left.total() / 1e6;
  std::vector<std::string> presets;
  {
    std::stringstream ss(presets_list);
    std::string p;
    while (std::getline(ss, p, ',')) presets.push_back(p);
  }
  std::printf("pair %dx%d, %d disparities, %d reps, SAD kernel %s, hardware threads %d\n\n", left.cols, left.rows, max_disp,
              reps, vitrine::stereo::SimdLevelName(vitrine::stereo::ActiveSimdLevel()), cv::getNumberOfCPUs());
  std::printf("| method | threads | wall ms (median) | CPU ms (median) | Mpix/s wall | Mpix/s per CPU-s | wall ratio vs SGBM-3WAY | density %% |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  std::vector<std::pair<std::string, std::vector<std::pair<std::string, double>>>> stage_table;
  for (int threads : ParseList(threads_list)) {
    cv::setNumThreads(threads);
    const int bs = 5;
    auto sgbm = cv::StereoSGBM::create(0, (max_disp + 15) / 16 * 16, bs, 8 * bs * bs, 32 * bs * bs, 1, 0, 10, 100, 32,
                                       cv::StereoSGBM::MODE_SGBM_3WAY);
    std::vector<vitrine::stereo::SElasOptions> opts;
    std::vector<vitrine::stereo::SElasMatcher> matchers;
    for (const auto& p : presets) {
      auto o = vitrine::stereo::SElasPreset(p);
      o.disp_max = max_disp - 1;
      o.threads = threads;
      o.check_rectification = false;  // a one-off check, not part of per-frame matching
      opts.push_back(o);
      matchers.emplace_back(o);  // keeps its buffers between frames, as a camera stream would
    }
    std::vector<double> sg_wall, sg_cpu;
    std::vector<std::vector<double>> ours_wall(opts.size()), ours_cpu(opts.size());
    // Stage name -> times, in pipeline order.
    std::vector<std::vector<std::pair<std::string, std::vector<double>>>> stages(opts.size());
    std::vector<double> density(opts.size());
    double sg_density = 0;
    for (int rep = -1; rep < reps; ++rep) {  // rep -1 = warm-up
      {
        cv::Mat disp;
        const double w0 = WallMs(), c0 = CpuMs();
        sgbm->compute(gl, gr, disp);
        const double w1 = WallMs(), c1 = CpuMs();
        if (rep >= 0) sg_wall.push_back(w1 - w0), sg_cpu.push_back(c1 - c0);
        sg_density = 100.0 * cv::countNonZero(disp >= 0) / disp.total();
      }
      for (size_t i = 0; i < opts.size(); ++i) {
        const double w0 = WallMs(), c0 = CpuMs();
        const auto res = matchers[i].Compute(left, right);
        const double w1 = WallMs(), c1 = CpuMs();
        if (rep < 0) continue;
        ours_wall[i].push_back(w1 - w0), ours_cpu[i].push_back(c1 - c0);
        for (const auto& [name, ms] : threads == 1 ? res.stage_cpu_ms : res.stage_ms) {
          auto it = std::find_if(stages[i].begin(), stages[i].end(), [&](const auto& e) { return e.first == name; });
          if (it == stages[i].end()) stages[i].emplace_back(name, std::vector<double>{ms});
          else it->second.push_back(ms);
        }
        density[i] = 100 * res.Density();
        if (!save.empty() && i == 0 && rep == 0) {
          cv::Mat vis;
          res.left.copyTo(vis);
          vis.setTo(0, vis == std::numeric_limits<float>::infinity());
          vis.convertTo(vis, CV_8U, 255.0 / max_disp);
          cv::imwrite(save, vis);
        }
      }
    }
    const double sgw = Median(sg_wall), sgc = Median(sg_cpu);
    std::printf("| SGBM-3WAY (OpenCV) | %d | %.1f | %.1f | %.2f | %.2f | 1.00 | %.1f |\n", threads, sgw, sgc, mpix / sgw * 1e3,
                mpix / sgc * 1e3, sg_density);
    for (size_t i = 0; i < opts.size(); ++i) {
      const double w = Median(ours_wall[i]), c = Median(ours_cpu[i]);
      std::printf("| S-ELAS %s | %d | %.1f | %.1f | %.2f | %.2f | %.2fx (>1 = faster than SGBM) | %.1f |\n", presets[i].c_str(), threads, w, c,
                  mpix / w * 1e3, mpix / c * 1e3, sgw / w, density[i]);
      stage_table.emplace_back(presets[i] + ", " + std::to_string(threads) + " thr",
                               std::vector<std::pair<std::string, double>>{});
      for (const auto& [name, v] : stages[i]) stage_table.back().second.emplace_back(name, Median(v));
    }
  }
  std::printf("\nPer-stage ms (median; CPU time for 1 thread, wall time otherwise):\n\n");
  for (const auto& [config, st] : stage_table) {
    std::printf("%s:", config.c_str());
    for (const auto& [name, ms] : st) std::printf(" %s %.1f |", name.c_str(), ms);
    std::printf("\n");
  }
  return 0;
}
