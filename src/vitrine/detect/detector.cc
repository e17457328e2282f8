#include "vitrine/detect/detector.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::detect {

namespace {

// One network input derived from an image: the full frame, its mirror, or a tile.
struct View {
  int image = 0;
  cv::Rect region;  // in the image
  bool flipped = false;
};

cv::Mat ToBgr8(const cv::Mat& image) {
  if (image.empty()) throw InputError("image", "empty image");
  if (image.depth() != CV_8U) throw InputError("image", "expected an 8-bit image");
  cv::Mat bgr;
  if (image.channels() == 1)
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  else if (image.channels() == 4)
    cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
  else if (image.channels() == 3)
    bgr = image;
  else
    throw InputError("image", fmt::format("{} channels not supported", image.channels()));
  return bgr;
}

}  // namespace

void DetectorOptions::Check() const {
  ProblemList p("detector options");
  const bool darknet = !darknet_cfg.empty() || !darknet_weights.empty();
  p.Require(darknet != !onnx.empty(), "give either a darknet cfg + weights or an ONNX model (not both, not neither)");
  p.Require(!darknet || (!darknet_cfg.empty() && !darknet_weights.empty()), "a darknet model needs both cfg and weights");
  p.Require(input_size.width >= 0 && input_size.height >= 0 && input_size.width % 32 == 0 && input_size.height % 32 == 0 &&
                input_size.width <= kMaxInputSide && input_size.height <= kMaxInputSide,
            fmt::format("--input-size must be a multiple of 32 in [32, {}] (0: the model's), got {}x{}", kMaxInputSide,
                        input_size.width, input_size.height));
  p.Require(conf_threshold >= 0 && conf_threshold <= 1, fmt::format("--conf must be in [0, 1], got {}", conf_threshold));
  p.Require(nms_threshold > 0 && nms_threshold <= 1, fmt::format("--nms must be in (0, 1], got {}", nms_threshold));
  p.Require(max_detections >= 0, fmt::format("--max-dets must be >= 0, got {}", max_detections));
  p.Require(tiles >= 0 && tiles <= 6, fmt::format("--tiles must be in [0, 6], got {}", tiles));
  p.Require(tile_overlap >= 0 && tile_overlap < 0.9, "tile overlap must be in [0, 0.9)");
  p.Require(threads >= 0, fmt::format("--threads must be >= 0, got {}", threads));
  p.ThrowIfAny();
}

std::vector<std::string> ReadClassNames(const std::filesystem::path& path) {
  std::string text = ReadFile(path);
  std::vector<std::string> names;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(pos, end - pos);
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) names.push_back(line);
    pos = end + 1;
  }
  if (names.empty()) throw InputError(path.string(), "no class names");
  return names;
}

std::vector<eval::CocoCategory> CategoriesForNames(const std::vector<std::string>& names) {
  static const std::vector<std::pair<std::string, std::string>> kDarknet = {
      {"sofa", "couch"}, {"tvmonitor", "tv"}, {"diningtable", "dining table"}, {"pottedplant", "potted plant"},
      {"motorbike", "motorcycle"}, {"aeroplane", "airplane"}};
  std::vector<eval::CocoCategory> cats;
  for (size_t i = 0; i < names.size(); ++i) {
    std::string name = names[i];
    for (const auto& [dk, coco] : kDarknet)
      if (name == dk) name = coco;
    eval::CocoCategory c{static_cast<int>(i) + 1, name, ""};
    if (names.size() == 80) {
      // A COCO-80 model: ids by COCO name.
      for (const auto& k : eval::Coco80Categories())
        if (k.name == name) c = k;
    }
    cats.push_back(c);
  }
  return cats;
}

struct Detector::Impl {
  // The buffer importer does not notice a short weights file (it reads past the
  // end silently): compare the parameters the cfg needs with what the file holds.
  void CheckWeightCount(cv::dnn::Net& net, size_t bytes) const {
    size_t params = 0;
    for (const auto& name : net.getLayerNames())
      for (const auto& b : net.getLayer(name)->blobs) params += b.total();
    const size_t header = 20;  // major, minor, revision (int32), seen (size_t)
    const size_t floats = bytes > header ? (bytes - header) / 4 : 0;
    // OpenCV adds a few constants of its own; a real mismatch is thousands of values.
    if (floats + 256 < params)
      throw InputError(opt.darknet_weights.string(),
                       fmt::format("truncated or not for this cfg: holds {} values, {} needs about {}", floats,
                                   opt.darknet_cfg.filename().string(), params));
    if (floats > params + params / 100 + 256)
      spdlog::warn("{}: holds {} values, {} uses only about {} (wrong cfg?)", opt.darknet_weights.string(), floats,
                   opt.darknet_cfg.filename().string(), params);
  }

  DetectorOptions opt;
  cv::dnn::Net net;
  std::vector<std::string> out_names;
  std::vector<eval::CocoCategory> classes;
  cv::Size input;
  bool darknet = false;
  bool letterbox = false;
  std::vector<bool> keep;  // per class index

  explicit Impl(const DetectorOptions& o) : opt(o) {
    opt.Check();
    darknet = !opt.darknet_cfg.empty();
    cv::Size net_size(0, 0);
    try {
      if (darknet) {
        RequireReadableFile(opt.darknet_cfg);
        RequireReadableFile(opt.darknet_weights);
        // OpenCV's [yolo] layer zeroes class scores <= `thresh` (default 0.2 when the cfg
        // sets none), which truncates precision/recall curves: let every score through.
        std::string cfg = RewriteDarknetCfg(ReadFile(opt.darknet_cfg), 0.0f, &net_size);
        if (cfg.find("[net]") == std::string::npos && cfg.find("[network]") == std::string::npos)
          throw InputError(opt.darknet_cfg.string(), "not a darknet cfg (no [net] section)");
        if (net_size.width < 0 || net_size.height < 0 || net_size.width > kMaxInputSide ||
            net_size.height > kMaxInputSide)
          throw InputError(opt.darknet_cfg.string(), fmt::format("[net] width/height {}x{} is not in [1, {}]",
                                                                 net_size.width, net_size.height, kMaxInputSide));
        std::string weights = ReadFile(opt.darknet_weights);
        try {
          net = cv::dnn::readNetFromDarknet(cfg.data(), cfg.size(), weights.data(), weights.size());
        } catch (const cv::Exception& e) {
          throw InputError(opt.darknet_cfg.string() + " + " + opt.darknet_weights.string(),
                           fmt::format("cannot load the darknet model: {}", e.err));
        }
        CheckWeightCount(net, weights.size());
      } else {
        RequireReadableFile(opt.onnx);
        try {
          net = cv::dnn::readNetFromONNX(opt.onnx.string());
        } catch (const cv::Exception& e) {
          throw InputError(opt.onnx.string(), fmt::format("cannot load the ONNX model: {}", e.err));
        }
      }
    } catch (const InputError&) {
      throw;
    }
    if (net.empty()) throw InputError(darknet ? opt.darknet_cfg.string() : opt.onnx.string(), "the model is empty");
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    out_names = net.getUnconnectedOutLayersNames();
    if (opt.threads > 0) cv::setNumThreads(opt.threads);
    classes = opt.names.empty() ? eval::Coco80Categories() : CategoriesForNames(ReadClassNames(opt.names));
    input = opt.input_size.area() > 0 ? opt.input_size
            : (darknet && net_size.area() > 0) ? net_size
                                                : cv::Size(640, 640);
    letterbox = opt.resize == ResizeMode::kAuto ? !darknet : opt.resize == ResizeMode::kLetterbox;
    keep.assign(classes.size(), opt.keep_classes.empty());
    for (int k : opt.keep_classes) {
      if (k < 0 || k >= static_cast<int>(classes.size()))
        throw OptionsError(fmt::format("class index {} out of range (model has {} classes)", k, classes.size()));
      keep[k] = true;
    }
  }

  std::vector<View> ViewsOf(int image_index, cv::Size size) const {
    std::vector<View> views{{image_index, cv::Rect(0, 0, size.width, size.height), false}};
    if (opt.flip_tta) views.push_back({image_index, views[0].region, true});
    if (opt.tiles >= 2) {
      const int n = opt.tiles;
      const double tw = size.width / (n - (n - 1) * opt.tile_overlap);
      const double th = size.height / (n - (n - 1) * opt.tile_overlap);
      for (int ty = 0; ty < n; ++ty)
        for (int tx = 0; tx < n; ++tx) {
          int x0 = static_cast<int>(std::round(tx * tw * (1 - opt.tile_overlap)));
          int y0 = static_cast<int>(std::round(ty * th * (1 - opt.tile_overlap)));
          int x1 = std::min(size.width, static_cast<int>(std::round(x0 + tw)));
          int y1 = std::min(size.height, static_cast<int>(std::round(y0 + th)));
          views.push_back({image_index, cv::Rect(x0, y0, x1 - x0, y1 - y0), false});
        }
    }
    return views;
  }

  // Flip TTA: NMS within each full-frame view, then weighted box fusion across the
  // two views: boxes of one class with IoU >= 0.55 from different views are merged
  // (score-weighted box, score = sum / 2), so an object seen in one view only keeps
  // half its score. This lifts precision where plain NMS over the union would keep
  // every one-view false positive. Tile candidates (kind 2) pass through unchanged.
  static std::vector<Candidate> FuseFullFrameViews(const std::vector<Candidate>& cands, float conf) {
    std::vector<Candidate> view[2], out;
    for (const Candidate& c : cands) (c.batch_index < 2 ? view[c.batch_index] : out).push_back(c);
    struct Cluster {
      Candidate fused;
      double wsum = 0, x0 = 0, y0 = 0, x1 = 0, y1 = 0;
      bool has[2] = {false, false};
    };
    std::vector<Candidate> pool;
    for (int v = 0; v < 2; ++v)
      for (int k : ClassWiseNms(view[v], 0.45f, 0)) pool.push_back(view[v][k]);
    std::stable_sort(pool.begin(), pool.end(), [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
    std::vector<Cluster> clusters;
    for (const Candidate& c : pool) {
      int best = -1;
      double best_iou = 0.55;
      for (size_t j = 0; j < clusters.size(); ++j) {
        const Cluster& cl = clusters[j];
        if (cl.fused.class_index != c.class_index || cl.has[c.batch_index]) continue;
        const cv::Rect2f& a = cl.fused.box;
        double inter = (a & c.box).area();
        double iou = inter / (a.area() + c.box.area() - inter);
        if (iou >= best_iou) best = static_cast<int>(j), best_iou = iou;
      }
      if (best < 0) {
        clusters.push_back({c});
        best = static_cast<int>(clusters.size()) - 1;
      }
      Cluster& cl = clusters[best];
      cl.has[c.batch_index] = true;
      cl.wsum += c.score;
      cl.x0 += c.score * c.box.x, cl.y0 += c.score * c.box.y;
      cl.x1 += c.score * (c.box.x + c.box.width), cl.y1 += c.score * (c.box.y + c.box.height);
      cl.fused.box = cv::Rect2f(static_cast<float>(cl.x0 / cl.wsum), static_cast<float>(cl.y0 / cl.wsum),
                                static_cast<float>((cl.x1 - cl.x0) / cl.wsum), static_cast<float>((cl.y1 - cl.y0) / cl.wsum));
    }
    for (Cluster& cl : clusters) {
      cl.fused.score = static_cast<float>(cl.wsum / 2.0);
      if (cl.fused.score >= conf) out.push_back(cl.fused);
    }
    return out;
  }

  std::vector<std::vector<Detection>> Run(const std::vector<cv::Mat>& images) {
    std::vector<cv::Mat> bgr;
    std::vector<View> views;
    for (size_t i = 0; i < images.size(); ++i) {
      bgr.push_back(ToBgr8(images[i]));
      auto v = ViewsOf(static_cast<int>(i), bgr.back().size());
      views.insert(views.end(), v.begin(), v.end());
    }
    std::vector<cv::Mat> inputs;
    std::vector<InputTransform> transforms;
    for (const View& v : views) {
      cv::Mat crop = bgr[v.image](v.region);
      if (v.flipped) cv::flip(crop, crop, 1);
      transforms.push_back(letterbox ? InputTransform::Letterbox(crop.size(), input)
                                     : InputTransform::Stretch(crop.size(), input));
      inputs.push_back(ApplyInputTransform(crop, transforms.back()));
    }
    cv::Mat blob = cv::dnn::blobFromImages(inputs, 1.0 / 255.0, cv::Size(), cv::Scalar(), /*swapRB=*/true, /*crop=*/false);
    std::vector<cv::Mat> outs;
    try {
      net.setInput(blob);
      net.forward(outs, out_names);
    } catch (const cv::Exception& e) {
      throw InputError(darknet ? opt.darknet_cfg.string() : opt.onnx.string(),
                       fmt::format("forward pass failed at input {}x{}: {}", input.width, input.height, e.err));
    }
    const int nc = static_cast<int>(classes.size());
    const int B = static_cast<int>(views.size());
    std::vector<std::vector<Candidate>> per_image(images.size());
    for (const cv::Mat& out : outs) {
      // A darknet model's [B, N, 5 + C] has the shape of a YOLOv5 output but other semantics.
      OutputLayout layout = opt.layout != OutputLayout::kAuto ? opt.layout
                            : darknet                        ? OutputLayout::kDarknet
                                                             : DetectLayout(out, nc, "model output");
      // The darknet layer stacks the batch in rows; ONNX exports keep a batch axis.
      for (int b = 0; b < B; ++b) {
        for (Candidate c : DecodeOutput(out, layout, input, opt.conf_threshold, nc, B, b)) {
          if (c.class_index >= nc || !keep[c.class_index]) continue;
          const View& v = views[b];
          cv::Rect2f r = transforms[b].ToImage(c.box);
          if (v.flipped) r.x = v.region.width - r.x - r.width;
          r.x += v.region.x;
          r.y += v.region.y;
          c.box = r;
          c.batch_index = v.flipped ? 1 : (v.region.size() == bgr[v.image].size() ? 0 : 2);  // view kind
          if (c.box.width <= 0 || c.box.height <= 0) continue;
          per_image[v.image].push_back(c);
        }
      }
    }
    std::vector<std::vector<Detection>> result(images.size());
    for (size_t i = 0; i < images.size(); ++i) {
      const auto cands = opt.flip_tta ? FuseFullFrameViews(per_image[i], opt.conf_threshold) : per_image[i];
      for (int k : ClassWiseNms(cands, opt.nms_threshold, opt.max_detections)) {
        const Candidate& c = cands[k];
        result[i].push_back({c.box, c.class_index, classes[c.class_index].id, c.score});
      }
    }
    return result;
  }
};

Detector::Detector(const DetectorOptions& options) : impl_(std::make_unique<Impl>(options)) {}
Detector::~Detector() = default;
Detector::Detector(Detector&&) noexcept = default;
Detector& Detector::operator=(Detector&&) noexcept = default;

std::vector<Detection> Detector::Detect(const cv::Mat& image) { return impl_->Run({image})[0]; }
std::vector<std::vector<Detection>> Detector::DetectBatch(const std::vector<cv::Mat>& images) {
  if (images.empty()) return {};
  return impl_->Run(images);
}
const std::vector<eval::CocoCategory>& Detector::classes() const { return impl_->classes; }
cv::Size Detector::input_size() const { return impl_->input; }
const DetectorOptions& Detector::options() const { return impl_->opt; }

cv::Mat DrawDetections(const cv::Mat& image, const std::vector<Detection>& dets,
                       const std::vector<eval::CocoCategory>& classes) {
  cv::Mat out = ToBgr8(image).clone();
  const double scale = std::max(0.4, out.cols / 1600.0);
  const int thick = std::max(1, static_cast<int>(std::round(out.cols / 400.0)));
  // Draw low scores first so that confident boxes stay on top.
  std::vector<const Detection*> order;
  for (const auto& d : dets) order.push_back(&d);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->score < b->score; });
  for (const Detection* d : order) {
    cv::RNG rng(static_cast<uint64_t>(d->class_index) * 7919 + 17);
    cv::Scalar colour(rng.uniform(40, 255), rng.uniform(40, 255), rng.uniform(40, 255));
    cv::Rect r(cv::Point(cvRound(d->box.x), cvRound(d->box.y)),
               cv::Point(cvRound(d->box.x + d->box.width), cvRound(d->box.y + d->box.height)));
    cv::rectangle(out, r, colour, thick);
    std::string name = d->class_index < static_cast<int>(classes.size()) ? classes[d->class_index].name
                                                                        : std::to_string(d->class_index);
    std::string label = fmt::format("{} {:.2f}", name, d->score);
    int base = 0;
    cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
    cv::Point org(r.x, std::max(ts.height + 2, r.y - 2));
    cv::rectangle(out, cv::Rect(org.x, org.y - ts.height - 2, ts.width + 2, ts.height + base + 2), colour, cv::FILLED);
    cv::putText(out, label, cv::Point(org.x + 1, org.y), cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
  return out;
}

}  // namespace vitrine::detect
