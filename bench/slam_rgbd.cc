// RGB-D (and stereo) tracking accuracy and speed: Vitrine SLAM beside OpenCV 4.6 contrib's
// rgbd::RgbdOdometry and rgbd::RgbdICPOdometry (frame-to-frame, poses chained) on the same
// frames, in one process, rounds alternating. Prints ATE (SE(3) Umeyama, as evo) and ms/frame
// (wall; CPU of the process beside it) for each, and the host.
//
//   bench_slam_rgbd [--tum DIR --associations FILE] [--kitti DIR] [--rounds N]
//
// Default data: ../shared/data/slam/tum_fr1_rpy (120 frames, fast rotation) and
// kitti_stereo_excerpt (51 stereo pairs, 60 m).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <opencv2/rgbd.hpp>
#include <string>
#include <vector>

#include "vitrine/core/host_info.h"
#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/slam/sequence.h"
#include "vitrine/slam/slam_system.h"

namespace {

using vitrine::Trajectory;
namespace slam = vitrine::slam;
using Clock = std::chrono::steady_clock;

struct Row {
  Row(std::string n) : name(std::move(n)) {}  // NOLINT: rows are listed by name
  std::string name;
  std::vector<double> ate, ms, cpu_ms, track_ms;
  int lost = 0, frames = 0;
};

std::vector<slam::InputFrame> LoadAll(const slam::SequenceOptions& options, slam::SequenceInfo& info) {
  auto sequence = slam::OpenSequence(options);
  info = sequence->info();
  std::vector<slam::InputFrame> frames;
  while (auto f = sequence->Next()) frames.push_back(std::move(*f));
  return frames;
}

double Ate(const slam::SequenceInfo& info, const Trajectory& est) {
  vitrine::eval::TrajectoryEvalOptions o;
  return vitrine::eval::EvaluateTrajectory(*info.ground_truth, est, o, "gt", "est").ate.rmse;
}

// Median tracking time of the frames, wall and process CPU time per frame since t0 / cpu0.
void RecordTimes(Row& row, std::vector<double> track_ms, Clock::time_point t0, double cpu0) {
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu = vitrine::ProcessCpuSeconds() - cpu0;
  const std::size_t n = track_ms.size();
  std::sort(track_ms.begin(), track_ms.end());
  row.track_ms.push_back(track_ms[n / 2]);
  row.ms.push_back(wall * 1e3 / n);
  row.cpu_ms.push_back(cpu * 1e3 / n);
  row.frames = static_cast<int>(n);
}

void RunVitrine(const slam::SequenceInfo& info, const std::vector<slam::InputFrame>& frames, bool deterministic, Row& row) {
  slam::SlamOptions options;
  options.deterministic = deterministic;
  options.dense_enabled = false;
  const double cpu0 = vitrine::ProcessCpuSeconds();
  const auto t0 = Clock::now();
  slam::SlamSystem system(info, options);
  std::vector<double> track;
  for (const auto& f : frames) {
    const auto& r = system.AddFrame(f);
    track.push_back(r.track_seconds * 1e3);
    row.lost += r.state == slam::TrackState::kLost;
  }
  system.Finish();
  RecordTimes(row, track, t0, cpu0);
  // Every frame gets a pose (as trajectory.txt does).
  Trajectory est = system.FrameTrajectory();
  row.ate.push_back(Ate(info, est));
}

void RunOpenCv(const slam::SequenceInfo& info, const std::vector<slam::InputFrame>& frames, bool icp, Row& row) {
  const cv::Mat K(info.camera.K());
  cv::Ptr<cv::rgbd::Odometry> odometry;
  if (icp) odometry = cv::makePtr<cv::rgbd::RgbdICPOdometry>(K);
  else odometry = cv::makePtr<cv::rgbd::RgbdOdometry>(K);
  const double cpu0 = vitrine::ProcessCpuSeconds();
  const auto t0 = Clock::now();
  Trajectory est;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  cv::Mat prev_grey, prev_depth;
  std::vector<double> track;
  for (const auto& f : frames) {
    const auto s = Clock::now();
    cv::Mat grey;
    if (f.image.channels() == 3) cv::cvtColor(f.image, grey, cv::COLOR_BGR2GRAY);
    else grey = f.image;
    cv::Mat depth = f.depth.clone();
    if (!prev_grey.empty()) {
      cv::Mat Rt;
      const bool ok = odometry->compute(prev_grey, prev_depth, cv::Mat(), grey, depth, cv::Mat(), Rt);
      if (ok) {
        Eigen::Matrix4d m;
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) m(r, c) = Rt.at<double>(r, c);
        Eigen::Isometry3d dst_from_src(m);
        world_from_camera = world_from_camera * dst_from_src.inverse();
      } else {
        ++row.lost;
      }
    }
    est.push_back({f.timestamp, world_from_camera});
    prev_grey = grey;
    prev_depth = depth;
    track.push_back(std::chrono::duration<double>(Clock::now() - s).count() * 1e3);
  }
  RecordTimes(row, track, t0, cpu0);
  row.ate.push_back(Ate(info, est));
}

std::string Range(const std::vector<double>& v, const char* format) {
  if (v.empty()) return "-";
  const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  char a[64], b[64];
  std::snprintf(a, sizeof a, format, *lo);
  std::snprintf(b, sizeof b, format, *hi);
  return *lo == *hi ? std::string(a) : std::string(a) + "-" + b;
}

void Print(const std::string& title, const std::vector<Row>& rows) {
  std::printf("\n%s\n", title.c_str());
  std::printf("| method | ATE rmse [m] | tracking ms/frame (median) | wall ms/frame | CPU ms/frame | lost frames |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    std::printf("| %s | %s | %s | %s | %s | %d |\n", r.name.c_str(), Range(r.ate, "%.4f").c_str(), Range(r.track_ms, "%.1f").c_str(),
                Range(r.ms, "%.1f").c_str(), Range(r.cpu_ms, "%.1f").c_str(), r.lost);
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Vitrine SLAM vs OpenCV RGB-D odometry (ATE, ms/frame) on TUM fr1/rpy; stereo on the KITTI excerpt"};
  const std::string shared = VITRINE_SHARED_DATA_DEFAULT;
  std::string tum = shared + "/slam/tum_fr1_rpy", associations, kitti = shared + "/slam/kitti_stereo_excerpt";
  int rounds = 3;
  bool no_kitti = false;
  app.add_option("--tum", tum, "TUM RGB-D folder")->capture_default_str();
  app.add_option("--associations", associations, "TUM associations (default: associations_block.txt in --tum when present)");
  app.add_option("--kitti", kitti, "KITTI stereo folder")->capture_default_str();
  app.add_flag("--no-kitti", no_kitti, "Skip the stereo table");
  app.add_option("--rounds", rounds, "Alternating rounds")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  std::printf("host: %s\n", vitrine::DescribeHost().c_str());

  slam::SequenceOptions o;
  o.kind = slam::DatasetKind::kTum;
  o.path = tum;
  o.associations = associations.empty() && vitrine::fs::exists(vitrine::fs::path(tum) / "associations_block.txt")
                       ? vitrine::fs::path(tum) / "associations_block.txt"
                       : vitrine::fs::path(associations);
  slam::SequenceInfo info;
  const auto frames = LoadAll(o, info);
  std::vector<Row> rows = {{"Vitrine RGB-D SLAM (threads)"}, {"Vitrine RGB-D SLAM (deterministic)"},
                           {"OpenCV RgbdOdometry"}, {"OpenCV RgbdICPOdometry"}};
  for (int round = 0; round < rounds; ++round) {
    RunVitrine(info, frames, false, rows[0]);
    RunOpenCv(info, frames, false, rows[2]);
    RunVitrine(info, frames, true, rows[1]);
    RunOpenCv(info, frames, true, rows[3]);
    std::fprintf(stderr, "round %d/%d done\n", round + 1, rounds);
  }
  for (auto& r : rows) r.lost /= std::max(1, rounds);
  Print(info.description + ", " + std::to_string(rounds) + " rounds (ranges over rounds)", rows);

  if (!no_kitti) {
    slam::SequenceOptions k;
    k.kind = slam::DatasetKind::kKitti;
    k.mode = slam::SensorMode::kStereo;
    k.path = kitti;
    slam::SequenceInfo kinfo;
    const auto kframes = LoadAll(k, kinfo);
    std::vector<Row> krows = {{"Vitrine stereo SLAM (threads)"}, {"Vitrine stereo SLAM (deterministic)"}};
    for (int round = 0; round < rounds; ++round) {
      RunVitrine(kinfo, kframes, false, krows[0]);
      RunVitrine(kinfo, kframes, true, krows[1]);
    }
    for (auto& r : krows) r.lost /= std::max(1, rounds);
    Print(kinfo.description + ", " + std::to_string(rounds) + " rounds", krows);
  }
  return 0;
}
