#include "vitrine/detect/detector.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/anchor_free_decode.h"
#include "vitrine/detect/box_fusion.h"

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
  for (float t : class_thresholds)
    p.Require(t >= 0 && t <= 1, fmt::format("per-class score thresholds must be in [0, 1], got {}", t));
  p.Require(reg_max >= 1 && reg_max <= 64, fmt::format("reg_max must be in [1, 64], got {}", reg_max));
  for (int s : strides) p.Require(s >= 1 && s <= 1024, fmt::format("strides must be in [1, 1024], got {}", s));
  const InputNormalisation& n = normalisation;
  p.Require(std::isfinite(n.scale) && n.scale > 0, fmt::format("input scale must be > 0, got {}", n.scale));
  for (int c = 0; c < 3; ++c)
    p.Require(std::isfinite(n.mean[c]) && std::isfinite(n.std[c]) && n.std[c] > 0,
              fmt::format("input mean must be finite and std > 0, got mean {} std {}", n.mean[c], n.std[c]));
  p.Require(std::isfinite(n.pad_value), "input pad value must be finite");
  p.ThrowIfAny();
}

std::vector<eval::CocoCategory> ModelClasses(const DetectorOptions& o) {
  return o.names.empty() ? eval::Coco80Categories() : CategoriesForNames(ReadClassNames(o.names));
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
  ResizeMode resize = ResizeMode::kStretch;
  std::vector<bool> keep;         // per class index
  std::vector<float> thresholds;  // per class index
  float candidate_conf = 0;       // lowest of them: what the decoders keep
  std::vector<int> strides;
  cv::Mat blob_buffer;

  std::string ModelName() const {
    if (!opt.description.empty()) return opt.description.string();
    return darknet ? opt.darknet_cfg.string() : opt.onnx.string();
  }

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
    classes = ModelClasses(opt);
    input = opt.input_size.area() > 0 ? opt.input_size
            : (darknet && net_size.area() > 0) ? net_size
                                                : cv::Size(640, 640);
    resize = opt.resize != ResizeMode::kAuto ? opt.resize : darknet ? ResizeMode::kStretch : ResizeMode::kLetterbox;
    if (!opt.class_thresholds.empty() && opt.class_thresholds.size() != classes.size())
      throw OptionsError(fmt::format("{} per-class score thresholds for a model with {} classes",
                                     opt.class_thresholds.size(), classes.size()));
    thresholds = opt.class_thresholds.empty() ? std::vector<float>(classes.size(), opt.conf_threshold) : opt.class_thresholds;
    candidate_conf = *std::min_element(thresholds.begin(), thresholds.end());
    strides = opt.strides;
    if (strides.empty() && opt.layout == OutputLayout::kPicoDet) strides = {8, 16, 32, 64};
    if (strides.empty() && opt.layout == OutputLayout::kYoloX) strides = {8, 16, 32};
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

  // Flip TTA: weighted box fusion of the two full-frame views (box_fusion.h), so an
  // object seen in one view only keeps half its score. Tile candidates (kind 2) pass
  // through to the final NMS unchanged.
  static std::vector<Candidate> FuseFullFrameViews(const std::vector<Candidate>& cands, const std::vector<float>& conf) {
    std::vector<std::vector<Candidate>> view(2);
    std::vector<Candidate> out;
    for (const Candidate& c : cands) (c.batch_index < 2 ? view[c.batch_index] : out).push_back(c);
    for (const Candidate& c : FuseBoxes(view, FusionOptions{}))
      if (c.score >= conf[c.class_index]) out.push_back(c);
    return out;
  }

  InputTransform TransformFor(cv::Size image) const {
    switch (resize) {
      case ResizeMode::kLetterbox: return InputTransform::Letterbox(image, input);
      case ResizeMode::kLetterboxTopLeft: return InputTransform::LetterboxTopLeft(image, input);
      default: return InputTransform::Stretch(image, input);
    }
  }

  // Network input blob of resized views: (pixel * scale - mean) / std per channel. Written into
  // one buffer kept between calls (a fresh multi-MB blob per frame costs page faults).
  const cv::Mat& MakeBlob(const std::vector<cv::Mat>& inputs) {
    const InputNormalisation& n = opt.normalisation;
    cv::Mat& blob = blob_buffer;
    cv::dnn::blobFromImages(inputs, blob, n.scale, cv::Size(), cv::Scalar(), n.swap_rb, /*crop=*/false);
    if (n.mean != std::array<double, 3>{0, 0, 0} || n.std != std::array<double, 3>{1, 1, 1}) {
      const size_t plane = static_cast<size_t>(input.width) * input.height;
      for (int b = 0; b < blob.size[0]; ++b)
        for (int c = 0; c < 3; ++c) {
          float* p = blob.ptr<float>(b, c);
          const float m = static_cast<float>(n.mean[c]), inv = static_cast<float>(1.0 / n.std[c]);
          for (size_t i = 0; i < plane; ++i) p[i] = (p[i] - m) * inv;
        }
    }
    return blob;
  }

  std::vector<cv::Mat> Forward(const cv::Mat& blob) {
    std::vector<cv::Mat> outs;
    try {
      net.setInput(blob);
      net.forward(outs, out_names);
    } catch (const cv::Exception& e) {
      throw InputError(ModelName(), fmt::format("forward pass failed at input {}x{}: {}", input.width, input.height, e.err));
    }
    return outs;
  }

  // Candidates of view `b` of a forward pass over `batch` views.
  std::vector<Candidate> Decode(const std::vector<cv::Mat>& outs, int batch, int b) const {
    const int nc = static_cast<int>(classes.size());
    if (opt.layout == OutputLayout::kPicoDet)
      return DecodePicoDet(outs, input, strides, opt.reg_max, candidate_conf, nc, batch, b, ModelName());
    std::vector<Candidate> cands;
    for (const cv::Mat& out : outs) {
      if (opt.layout == OutputLayout::kYoloX) {
        if (outs.size() != 1) throw InputError(ModelName(), fmt::format("a YOLOX head has 1 output, the model has {}", outs.size()));
        return DecodeYoloX(out, input, strides, candidate_conf, nc, batch, b, ModelName());
      }
      // A darknet model's [B, N, 5 + C] has the shape of a YOLOv5 output but other semantics.
      OutputLayout layout = opt.layout != OutputLayout::kAuto ? opt.layout
                            : darknet                        ? OutputLayout::kDarknet
                                                             : DetectLayout(out, nc, ModelName());
      // The darknet layer stacks the batch in rows; ONNX exports keep a batch axis.
      auto c = DecodeOutput(out, layout, input, candidate_conf, nc, batch, b);
      cands.insert(cands.end(), c.begin(), c.end());
    }
    return cands;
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
      transforms.push_back(TransformFor(crop.size()));
      inputs.push_back(ApplyInputTransform(crop, transforms.back(), opt.normalisation.interpolation,
                                           opt.normalisation.pad_value));
    }
    const int nc = static_cast<int>(classes.size());
    const int B = static_cast<int>(views.size());
    // Anchor-free exports have a fixed batch of one: one forward pass per view.
    const bool per_view = opt.layout == OutputLayout::kPicoDet || opt.layout == OutputLayout::kYoloX;
    std::vector<std::vector<Candidate>> per_image(images.size());
    std::vector<cv::Mat> outs;
    if (!per_view) outs = Forward(MakeBlob(inputs));
    for (int b = 0; b < B; ++b) {
      if (per_view) outs = Forward(MakeBlob({inputs[b]}));
      for (Candidate c : per_view ? Decode(outs, 1, 0) : Decode(outs, B, b)) {
        if (c.class_index < 0 || c.class_index >= nc || !keep[c.class_index] || !(c.score >= thresholds[c.class_index]))
          continue;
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
    std::vector<std::vector<Detection>> result(images.size());
    for (size_t i = 0; i < images.size(); ++i) {
      const auto cands = opt.flip_tta ? FuseFullFrameViews(per_image[i], thresholds) : per_image[i];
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
