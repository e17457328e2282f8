// End-to-end detection speed on 640x480 frames: Vitrine's Detector (BGR frame in,
// final class-wise-NMS'd detections out) against OpenCV's own high-level
// cv::dnn::DetectionModel on the same model, in the same process, alternating
// runs; wall and CPU time per frame. Default: the shipped Yolo-Fastest 1.1, 2 threads.
#include <sys/resource.h>

#include <cstdlib>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <thread>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/detect/detector.h"
#include "vitrine/detect/models.h"

namespace {

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct Timing {
  std::string name;
  double wall = 0, cpu = 0;
  long frames = 0;
  long detections = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Detection speed: Vitrine Detector vs cv::dnn::DetectionModel, 640x480 frames"};
  std::string images = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/detection/coco_val2017_indoor/images/*.jpg";
  std::string cfg, weights;
  int threads = 2, rounds = 5, frames_per_round = 60, input = 0;
  float conf = 0.25f;
  app.add_option("--images", images, "Frames (resized to 640x480)");
  app.add_option("--model", cfg, "Darknet cfg (default: shipped Yolo-Fastest 1.1)");
  app.add_option("--weights", weights, "Darknet weights");
  app.add_option("--threads", threads, "OpenCV threads")->capture_default_str();
  app.add_option("--rounds", rounds, "Alternating rounds")->capture_default_str();
  app.add_option("--frames", frames_per_round, "Frames per round and pipeline")->capture_default_str();
  app.add_option("--input-size", input, "Network input side (0 = model's)");
  app.add_option("--conf", conf, "Confidence threshold")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  vitrine::detect::DetectorOptions opt = vitrine::detect::DefaultModelOptions();
  if (!cfg.empty()) opt.darknet_cfg = cfg, opt.darknet_weights = weights;
  opt.conf_threshold = conf;
  opt.threads = threads;
  opt.input_size = {input, input};
  cv::setNumThreads(threads);

  std::vector<cv::Mat> frames;
  for (const auto& f : vitrine::ExpandFileList({images})) {
    cv::Mat img = cv::imread(f.string()), r;
    cv::resize(img, r, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
    frames.push_back(r);
  }
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", frames[0], jpeg);

  vitrine::detect::Detector ours(opt);
  const cv::Size in = ours.input_size();
  cv::dnn::DetectionModel peer(opt.darknet_weights.string(), opt.darknet_cfg.string());
  peer.setInputParams(1 / 255.0, in, cv::Scalar(), /*swapRB=*/true, /*crop=*/false);
  peer.setNmsAcrossClasses(false);

  std::vector<Timing> t(4);
  t[0].name = "vitrine Detector, batch 1";
  t[1].name = "vitrine Detector, batch 4";
  t[2].name = "vitrine incl. JPEG decode (1 frame)";
  t[3].name = "cv::dnn::DetectionModel (peer)";
  auto measure = [&](Timing& tm, const std::function<long(int)>& run, int n, int step) {
    double w0 = cv::getTickCount(), c0 = CpuSeconds();
    long dets = 0;
    for (int i = 0; i < n; i += step) dets += run(i);
    tm.wall += (cv::getTickCount() - w0) / cv::getTickFrequency();
    tm.cpu += CpuSeconds() - c0;
    tm.frames += n;
    tm.detections += dets;
  };
  auto frame = [&](int i) -> const cv::Mat& { return frames[i % frames.size()]; };
  // Warm-up.
  ours.Detect(frames[0]);
  std::vector<int> ids;
  std::vector<float> scores;
  std::vector<cv::Rect> boxes;
  peer.detect(frames[0], ids, scores, boxes, conf, 0.45f);

  for (int r = 0; r < rounds; ++r) {
    measure(t[0], [&](int i) { return static_cast<long>(ours.Detect(frame(i)).size()); }, frames_per_round, 1);
    measure(t[3], [&](int i) {
      peer.detect(frame(i), ids, scores, boxes, conf, 0.45f);
      return static_cast<long>(boxes.size());
    }, frames_per_round, 1);
    measure(t[1], [&](int i) {
      std::vector<cv::Mat> b{frame(i), frame(i + 1), frame(i + 2), frame(i + 3)};
      long n = 0;
      for (const auto& d : ours.DetectBatch(b)) n += static_cast<long>(d.size());
      return n;
    }, frames_per_round, 4);
    measure(t[2], [&](int i) {
      (void)i;
      cv::Mat img = cv::imdecode(jpeg, cv::IMREAD_COLOR);
      return static_cast<long>(ours.Detect(img).size());
    }, frames_per_round, 1);
  }
  std::printf("Detection, end to end on 640x480 BGR frames: %s, input %dx%d, %d OpenCV thread(s), conf %.2f\n",
              opt.darknet_cfg.filename().string().c_str(), in.width, in.height, threads, conf);
  double load[1] = {0};
  getloadavg(load, 1);
  std::printf("%d alternating rounds x %d frames per pipeline (%zu distinct frames); load average %.1f on %u cores\n",
              rounds, frames_per_round, frames.size(), load[0], std::thread::hardware_concurrency());
  std::printf("(wall time counts waiting for a busy CPU; on an idle machine wall ~ CPU ms / threads used)\n\n");
  std::printf("| %-32s | %8s | %8s | %8s | %9s | %10s |\n", "pipeline", "wall ms", "FPS", "CPU ms", "dets/frm",
              "FPS/peer");
  std::printf("|%s|%s|%s|%s|%s|%s|\n", std::string(34, '-').c_str(), std::string(10, '-').c_str(),
              std::string(10, '-').c_str(), std::string(10, '-').c_str(), std::string(11, '-').c_str(),
              std::string(12, '-').c_str());
  const double peer_fps = t[3].frames / t[3].wall;
  for (const auto& tm : t) {
    double fps = tm.frames / tm.wall;
    std::printf("| %-32s | %8.2f | %8.1f | %8.2f | %9.2f | %10.2f |\n", tm.name.c_str(), 1e3 * tm.wall / tm.frames, fps,
                1e3 * tm.cpu / tm.frames, static_cast<double>(tm.detections) / tm.frames, fps / peer_fps);
  }
  return 0;
}
