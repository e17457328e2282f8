// End-to-end detection speed on 640x480 frames for each shipped model (or the models
// given): Vitrine's Detector (BGR frame in, thresholded class-wise-NMS'd detections out)
// against the same network's bare forward pass on a ready blob (what any caller pays at
// least), and, for Darknet models, OpenCV's own cv::dnn::DetectionModel. Same process,
// rounds alternating over all pipelines; wall and CPU time per frame.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <functional>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "vitrine/core/file_util.h"
#include "vitrine/core/host_info.h"
#include "vitrine/detect/detector.h"
#include "vitrine/detect/model_description.h"
#include "vitrine/detect/models.h"

namespace {

struct Timing {
  std::string name;
  std::function<long(size_t)> run;  // frame index
  size_t forward = 0;               // index of the same model's bare-forward-pass row
  double wall = 0, cpu = 0;
  long frames = 0, detections = 0;
};

cv::dnn::Net LoadNet(const vitrine::detect::DetectorOptions& o) {
  cv::dnn::Net net = o.onnx.empty() ? cv::dnn::readNetFromDarknet(o.darknet_cfg.string(), o.darknet_weights.string())
                                    : cv::dnn::readNetFromONNX(o.onnx.string());
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return net;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Detection speed per model: Vitrine Detector vs the bare forward pass (and cv::dnn::DetectionModel), 640x480"};
  std::string images = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/detection/coco_val2017_indoor/images/*.jpg";
  std::vector<std::string> models;
  int threads = 2, rounds = 3, frames_per_round = 20;
  app.add_option("--images", images, "Frames (resized to 640x480)");
  app.add_option("--model", models, "Model descriptions (default: every shipped model, YOLOX also at 416)");
  app.add_option("--threads", threads, "OpenCV threads")->capture_default_str();
  app.add_option("--rounds", rounds, "Alternating rounds")->capture_default_str();
  app.add_option("--frames", frames_per_round, "Frames per round and pipeline")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const std::string host = vitrine::DescribeHost();
  cv::setNumThreads(threads);

  std::vector<cv::Mat> frames;
  for (const auto& f : vitrine::ExpandFileList({images})) {
    cv::Mat img = cv::imread(f.string()), r;
    cv::resize(img, r, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
    frames.push_back(r);
  }
  if (frames.empty()) {
    std::fprintf(stderr, "no frames in %s\n", images.c_str());
    return 2;
  }

  struct Model {
    vitrine::detect::DetectorOptions opt;
    std::string label;
  };
  std::vector<Model> list;
  const auto dir = vitrine::detect::DefaultModelDir();
  if (models.empty()) {
    for (const char* m : {"yolo-fastest-1.1", "picodet-s-416", "yolox-nano"})
      list.push_back({vitrine::detect::ReadModelDescription(dir / m), ""});
    Model small{vitrine::detect::ReadModelDescription(dir / "yolox-nano"), ""};
    small.opt.input_size = {416, 416};
    list.push_back(small);
  } else {
    for (const auto& m : models) list.push_back({vitrine::detect::ReadModelDescription(m), ""});
  }

  std::vector<vitrine::detect::Detector> ours;
  std::vector<cv::dnn::Net> nets;
  std::vector<cv::dnn::DetectionModel> peers;
  std::vector<std::vector<cv::Mat>> blobs;  // per model and frame
  std::vector<Timing> t;
  for (auto& m : list) {
    m.opt.threads = threads;
    m.label = m.opt.model_name + " @" + std::to_string(m.opt.input_size.width);
    ours.emplace_back(m.opt);
    nets.push_back(LoadNet(m.opt));
    const cv::Size in = ours.back().input_size();
    // Every frame's blob with the model's own input scaling and channel order (activations, and
    // so the cost of exp in the heads, depend on the content); the per-channel std is left out.
    const auto& n = m.opt.normalisation;
    blobs.emplace_back();
    for (const cv::Mat& f : frames) {
      cv::Mat resized;
      cv::resize(f, resized, in);
      blobs.back().push_back(cv::dnn::blobFromImage(
          resized, n.scale, cv::Size(), cv::Scalar(n.mean[0] / n.scale, n.mean[1] / n.scale, n.mean[2] / n.scale), n.swap_rb, false));
    }
    if (m.opt.onnx.empty()) {
      peers.emplace_back(m.opt.darknet_weights.string(), m.opt.darknet_cfg.string());
      peers.back().setInputParams(1 / 255.0, in, cv::Scalar(), /*swapRB=*/true, /*crop=*/false);
      peers.back().setNmsAcrossClasses(false);
    }
  }
  size_t peer_index = 0;
  for (size_t k = 0; k < list.size(); ++k) {
    const float conf = list[k].opt.conf_threshold;
    const size_t forward_row = t.size() + 1;
    t.push_back({list[k].label + ": vitrine Detector", [&, k](size_t i) { return static_cast<long>(ours[k].Detect(frames[i]).size()); }, forward_row});
    t.push_back({list[k].label + ": forward pass only", [&, k](size_t i) {
                   std::vector<cv::Mat> outs;
                   nets[k].setInput(blobs[k][i]);
                   nets[k].forward(outs, nets[k].getUnconnectedOutLayersNames());
                   return 0L;
                 }, forward_row});
    if (list[k].opt.onnx.empty()) {
      const size_t p = peer_index++;
      t.push_back({list[k].label + ": cv::dnn::DetectionModel", [&, p, conf](size_t i) {
                     std::vector<int> ids;
                     std::vector<float> scores;
                     std::vector<cv::Rect> boxes;
                     peers[p].detect(frames[i], ids, scores, boxes, conf, 0.45f);
                     return static_cast<long>(boxes.size());
                   }, forward_row});
    }
  }
  for (auto& tm : t) tm.run(0);  // warm-up
  for (int r = 0; r < rounds; ++r)
    for (auto& tm : t) {
      const double w0 = cv::getTickCount(), c0 = vitrine::ProcessCpuSeconds();
      for (int i = 0; i < frames_per_round; ++i) tm.detections += tm.run((r * frames_per_round + i) % frames.size());
      tm.wall += (cv::getTickCount() - w0) / cv::getTickFrequency();
      tm.cpu += vitrine::ProcessCpuSeconds() - c0;
      tm.frames += frames_per_round;
    }
  std::printf("Detection, end to end on 640x480 BGR frames, %d OpenCV thread(s), each model at its own score threshold\n", threads);
  std::printf("Host: %s\n", host.c_str());
  std::printf("%d alternating rounds x %d frames per pipeline (%zu distinct frames)\n", rounds, frames_per_round, frames.size());
  std::printf("(wall counts waiting for a busy CPU; \"vs forward\" = the bare forward pass's wall / the pipeline's)\n\n");
  std::printf("| %-46s | %8s | %7s | %8s | %8s | %10s |\n", "pipeline", "wall ms", "FPS", "CPU ms", "dets/frm", "vs forward");
  std::printf("|%s|---------:|--------:|---------:|---------:|-----------:|\n", std::string(48, '-').c_str());
  for (const Timing& tm : t) {
    const Timing& fwd = t[tm.forward];
    std::printf("| %-46s | %8.2f | %7.1f | %8.2f | %8.2f | %10.2f |\n", tm.name.c_str(), 1e3 * tm.wall / tm.frames,
                tm.frames / tm.wall, 1e3 * tm.cpu / tm.frames, static_cast<double>(tm.detections) / tm.frames,
                (fwd.wall / fwd.frames) / (tm.wall / tm.frames));
  }
  return 0;
}
