// End-to-end speed of the twin loop (`vitrine twin run`): frames in, twin updated
// (boxes -> yaw -> floor positions -> TwinState), on 640x480 frames of the rendered
// synthetic office at 30 frames per simulated second (rendered once before timing and
// played forth and back, so the renderer is not counted). Schedules: the detector on
// every frame; on every n-th frame without and with the optical-flow tracker (frames as
// fast as the loop takes them); on its own thread with the tracker, frames released at
// the camera rate (a live source: is each frame finished before the next arrives?). Wall and CPU time
// (all threads) per frame, rounds alternating in one process. Default model:
// detect::DefaultModelOptions(); --boxes truth measures the loop itself with every object boxed.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <opencv2/core.hpp>
#include <string>
#include <thread>
#include <vector>

#include "vitrine/core/host_info.h"
#include "vitrine/detect/detector.h"
#include "vitrine/detect/models.h"
#include "vitrine/eval/detection_coco.h"
#include "vitrine/twin/frame_source.h"
#include "vitrine/twin/twin_pipeline.h"

namespace {

struct Mode {
  std::string name;
  vitrine::twin::DetectScheduleOptions schedule;
  bool paced = false;  // frames released at the camera rate (a live source), else as fast as the loop takes them
  double wall = 0, cpu = 0, busy = 0;
  long frames = 0, observations = 0, late = 0, lag = 0;
  double detect_ms = 0, track_ms = 0, yaw_ms = 0;
  int applied = 0;
};

}  // namespace

int main(int argc, char** argv) {
  namespace twin = vitrine::twin;
  CLI::App app{"Twin loop speed, end to end: frames in, twin updated (640x480 synthetic office, 30 frames per simulated second)"};
  int frames = 300, render = 60, rounds = 2, every = 3, threads = 2, width = 640, height = 480, input = 0;
  double fps = 30;
  std::string onnx, cfg, weights, boxes = "model";
  float conf = 0.25f;
  app.add_option("--frames", frames, "Frames per round and schedule")->capture_default_str();
  app.add_option("--render", render, "Distinct frames rendered (played forth and back)")->capture_default_str();
  app.add_option("--rounds", rounds, "Alternating rounds")->capture_default_str();
  app.add_option("--detect-every", every, "N of the every-n-th schedule")->capture_default_str();
  app.add_option("--fps", fps, "Camera rate: simulated time step, and the release rate of the paced rows")->capture_default_str();
  app.add_option("--threads", threads, "OpenCV threads")->capture_default_str();
  app.add_option("--width", width, "Frame width")->capture_default_str();
  app.add_option("--height", height, "Frame height")->capture_default_str();
  app.add_option("--boxes", boxes, "model | truth (the renderer's exact boxes: the loop's own cost with every object boxed)")->capture_default_str();
  app.add_option("--onnx", onnx, "ONNX model (default: the shipped default model)");
  app.add_option("--model", cfg, "Darknet cfg (with --weights)");
  app.add_option("--weights", weights, "Darknet weights");
  app.add_option("--input-size", input, "Network input side (0: the model's)");
  app.add_option("--conf", conf, "Confidence threshold")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const std::string host = vitrine::DescribeHost();  // load before our own work
  cv::setNumThreads(threads);

  vitrine::detect::DetectorOptions d = vitrine::detect::DefaultModelOptions();
  if (!onnx.empty()) d = {}, d.onnx = onnx;
  if (!cfg.empty()) d = {}, d.darknet_cfg = cfg, d.darknet_weights = weights;
  if (input > 0) d.input_size = {input, input};
  d.conf_threshold = conf;
  d.threads = threads;
  const twin::TwinPipelineOptions base;
  d.keep_classes = base.classes.ClassIndices(vitrine::eval::Coco80Categories());

  const cv::Size net = vitrine::detect::Detector(d).input_size();
  // Frames: the synthetic office, rendered once and played forth and back (smooth motion).
  twin::SyntheticOfficeOptions so;
  so.camera.width = width, so.camera.height = height, so.camera.supersample = 1;
  so.frame_interval_s = 1.0 / fps;
  so.duration_s = (render - 1) * so.frame_interval_s + 1e-9;
  auto source = twin::OpenSyntheticOffice(so);
  const vitrine::pose::PlaneCamera floor = *source->floor_camera();
  std::vector<twin::Frame> rendered;
  while (auto f = source->Next()) rendered.push_back(std::move(*f));
  if (rendered.size() < 2) return 1;
  auto frame_at = [&](int i) {
    const int n = static_cast<int>(rendered.size()), period = 2 * (n - 1);
    const int k = i % period;
    twin::Frame f = rendered[k < n ? k : period - k];
    f.index = i;
    f.time_s = i / fps;
    return f;
  };

  // (The thread schedule is only timed paced: unpaced, the loop would finish its frames
  // before the first detection came back.)
  std::vector<Mode> modes(4);
  modes[0].name = "detector on every frame";
  modes[0].schedule.track = false;
  modes[1].name = "every n-th frame (n = " + std::to_string(every) + "), no tracker";
  modes[1].schedule.detect_every = every;
  modes[1].schedule.track = false;
  modes[2].name = "every n-th frame (n = " + std::to_string(every) + ") + tracker";
  modes[2].schedule.detect_every = every;
  modes[3].name = "detector thread + tracker, paced";
  modes[3].schedule.async = true;
  modes[3].paced = true;
  auto make_boxes = [&](const twin::TwinPipelineOptions& po) -> std::unique_ptr<twin::BoxDetector> {
    if (boxes == "truth") return std::make_unique<twin::TruthBoxDetector>(po.classes);
    return std::make_unique<twin::ModelBoxDetector>(std::make_unique<vitrine::detect::Detector>(d), po.classes, po.min_score);
  };
  auto run = [&](Mode& m) {
    twin::TwinOptions to;
    to.grid_origin = {0, 0};
    twin::TwinPipelineOptions po = base;
    po.min_score = conf;
    po.schedule = m.schedule;
    twin::TwinState state(to);
    twin::TwinPipeline pipeline(make_boxes(po), twin::FloorMapper(floor), state, po);
    pipeline.Process(frame_at(0));  // t = 0: first forward pass, every class due, yaw of all desk objects (a 5-min event, not the loop)
    std::vector<twin::Frame> batch;
    for (int i = 1; i < frames; ++i) batch.push_back(frame_at(i));
    const auto start = std::chrono::steady_clock::now();
    const double w0 = cv::getTickCount(), c0 = vitrine::ProcessCpuSeconds();
    for (std::size_t i = 0; i < batch.size(); ++i) {
      const auto release = start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(i / fps));
      if (m.paced) std::this_thread::sleep_until(release);
      const auto t0 = std::chrono::steady_clock::now();
      const twin::FrameReport r = pipeline.Process(batch[i]);
      const auto t1 = std::chrono::steady_clock::now();
      m.busy += std::chrono::duration<double>(t1 - t0).count();
      if (m.paced && t1 > release + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(1 / fps))) m.late++;
      m.observations += static_cast<long>(r.observations.size());
      if (r.detected_on >= 0) m.detect_ms += r.detect_ms, m.applied++, m.lag += r.index - r.detected_on;
      m.track_ms += r.track_ms, m.yaw_ms += r.yaw_ms;
    }
    m.wall += (cv::getTickCount() - w0) / cv::getTickFrequency();
    m.cpu += vitrine::ProcessCpuSeconds() - c0;
    m.frames += static_cast<long>(batch.size());
  };
  for (int r = 0; r < rounds; ++r)
    for (auto& m : modes) run(m);

  std::printf("Twin loop, end to end (frames in, twin updated) on %dx%d synthetic-office frames, %.0f frames per simulated second\n", width, height, fps);
  if (boxes == "truth") std::printf("boxes: the renderer's exact boxes (no model)");
  else std::printf("model %s, input %dx%d, conf %.2f", (d.onnx.empty() ? d.darknet_cfg : d.onnx).filename().string().c_str(), net.width, net.height, conf);
  std::printf("; %d OpenCV thread(s); %d rounds x %d frames per schedule (%zu rendered, played forth and back; frame 0 untimed)\n", threads, rounds,
              frames - 1, rendered.size());
  std::printf("host: %s\n", host.c_str());
  std::printf("(wall counts waiting for a busy CPU; CPU: all threads; busy: this thread inside Process; detect ms: per applied detection,\n"
              " on the worker for the thread rows; late: paced frames finished after the next one arrived)\n\n");
  std::printf("| %-38s | %7s | %8s | %8s | %8s | %8s | %9s | %6s | %8s | %8s | %6s |\n", "schedule", "FPS", "wall ms", "CPU ms", "busy ms", "detects",
              "detect ms", "lag", "track ms", "obs/frm", "late");
  std::printf("|%s|", std::string(40, '-').c_str());
  for (int w : {8, 9, 9, 9, 9, 10, 7, 9, 9, 7}) std::printf("%s:|", std::string(w, '-').c_str());
  std::printf("\n");
  for (const auto& m : modes) {
    std::printf("| %-38s | %7.1f | %8.2f | %8.2f | %8.2f | %8.3f | %9.1f | %6.2f | %8.2f | %8.2f | %6s |\n", m.name.c_str(), m.frames / m.wall,
                1e3 * m.wall / m.frames, 1e3 * m.cpu / m.frames, 1e3 * m.busy / m.frames, static_cast<double>(m.applied) / m.frames,
                m.detect_ms / std::max(1, m.applied), static_cast<double>(m.lag) / std::max(1, m.applied), m.track_ms / m.frames, static_cast<double>(m.observations) / m.frames,
                m.paced ? std::to_string(m.late).c_str() : "-");
  }
  std::printf("\ndetects: detections applied per frame; lag: frames between the frame a detection was made on and the one it was applied on\n");
  return 0;
}
