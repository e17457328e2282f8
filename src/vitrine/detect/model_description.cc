#include "vitrine/detect/model_description.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::detect {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr size_t kMaxDescriptionBytes = 1 << 20;

class Reader {
 public:
  Reader(const json& j, std::string name) : j_(j), name_(std::move(name)) {}

  [[noreturn]] void Fail(const std::string& field, const std::string& problem) const {
    throw InputError(name_, fmt::format("\"{}\" {}", field, problem));
  }
  const json* Find(const json& obj, const std::string& key) const {
    auto it = obj.find(key);
    return it == obj.end() || it->is_null() ? nullptr : &*it;
  }
  std::string String(const json& obj, const std::string& key, const std::string& field, bool required) const {
    const json* v = Find(obj, key);
    if (!v) {
      if (required) Fail(field, "is missing");
      return {};
    }
    if (!v->is_string() || v->get_ref<const std::string&>().empty()) Fail(field, "must be a non-empty string");
    return v->get<std::string>();
  }
  double Number(const json& obj, const std::string& key, const std::string& field, double fallback, double lo,
                double hi) const {
    const json* v = Find(obj, key);
    if (!v) return fallback;
    if (!v->is_number()) Fail(field, "must be a number");
    const double d = v->get<double>();
    if (!std::isfinite(d) || d < lo || d > hi) Fail(field, fmt::format("must be in [{}, {}], got {}", lo, hi, d));
    return d;
  }
  int Integer(const json& obj, const std::string& key, const std::string& field, int fallback, int lo, int hi) const {
    const json* v = Find(obj, key);
    if (!v) return fallback;
    if (!v->is_number_integer()) Fail(field, "must be an integer");
    const auto d = v->get<std::int64_t>();
    if (d < lo || d > hi) Fail(field, fmt::format("must be in [{}, {}], got {}", lo, hi, d));
    return static_cast<int>(d);
  }
  std::array<double, 3> Triple(const json& obj, const std::string& key, const std::string& field,
                               std::array<double, 3> fallback, bool positive) const {
    const json* v = Find(obj, key);
    if (!v) return fallback;
    if (!v->is_array() || v->size() != 3) Fail(field, "must be an array of 3 numbers");
    std::array<double, 3> out{};
    for (int i = 0; i < 3; ++i) {
      if (!(*v)[i].is_number()) Fail(field, "must be an array of 3 numbers");
      out[i] = (*v)[i].get<double>();
      if (!std::isfinite(out[i]) || (positive && out[i] <= 0))
        Fail(field, positive ? "values must be finite and > 0" : "values must be finite");
    }
    return out;
  }
  // A file the description names, relative to it (checked by RequireFiles once every field is read).
  fs::path File(const fs::path& dir, const json& obj, const std::string& key, const std::string& field, bool required) {
    const std::string f = String(obj, key, field, required);
    if (f.empty()) return {};
    files_.emplace_back(field, dir / f);
    return files_.back().second;
  }
  void RequireFiles() const {
    for (const auto& [field, p] : files_) {
      std::error_code ec;
      if (!fs::is_regular_file(p, ec)) Fail(field, fmt::format("names {}, which is not a readable file", p.string()));
    }
  }

 private:
  const json& j_;
  std::string name_;
  std::vector<std::pair<std::string, fs::path>> files_;
};

int ParseInterpolation(const std::string& s, const Reader& r) {
  if (s.empty() || s == "linear") return cv::INTER_LINEAR;
  if (s == "cubic") return cv::INTER_CUBIC;
  if (s == "area") return cv::INTER_AREA;
  if (s == "nearest") return cv::INTER_NEAREST;
  r.Fail("input.interpolation", fmt::format("must be nearest, linear, cubic or area, got \"{}\"", s));
}

}  // namespace

bool IsModelDescription(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return fs::is_regular_file(path / "model.json", ec);
  return path.extension() == ".json";
}

DetectorOptions ReadModelDescription(const fs::path& path) {
  std::error_code ec;
  const fs::path file = fs::is_directory(path, ec) ? path / "model.json" : path;
  RequireReadableFile(file);
  if (fs::file_size(file, ec) > kMaxDescriptionBytes)
    throw InputError(file.string(), fmt::format("a model description is at most {} bytes", kMaxDescriptionBytes));
  return ParseModelDescription(ReadFile(file), file);
}

DetectorOptions ParseModelDescription(const std::string& text, const fs::path& path) {
  const std::string name = path.string();
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(name, fmt::format("not valid JSON ({})", e.what()));
  }
  if (!j.is_object()) throw InputError(name, "a model description must be a JSON object");
  Reader r(j, name);
  const fs::path dir = path.parent_path();
  DetectorOptions o;
  o.description = path;
  const std::string format = r.String(j, "format", "format", false);
  if (!format.empty() && format != "vitrine-detector 1")
    r.Fail("format", fmt::format("must be \"vitrine-detector 1\", got \"{}\"", format));
  o.model_name = r.String(j, "name", "name", true);
  const json* darknet = r.Find(j, "darknet");
  const bool has_onnx = r.Find(j, "onnx") != nullptr;
  if (has_onnx == (darknet != nullptr)) r.Fail("onnx", "or \"darknet\": give exactly one model file entry");
  if (has_onnx) {
    o.onnx = r.File(dir, j, "onnx", "onnx", true);
  } else {
    if (!darknet->is_object()) r.Fail("darknet", "must be an object {\"cfg\": ..., \"weights\": ...}");
    o.darknet_cfg = r.File(dir, *darknet, "cfg", "darknet.cfg", true);
    o.darknet_weights = r.File(dir, *darknet, "weights", "darknet.weights", true);
  }
  const std::string decoder = r.String(j, "decoder", "decoder", true);
  try {
    o.layout = ParseLayout(decoder);
  } catch (const OptionsError&) {
    r.Fail("decoder", fmt::format("\"{}\" is not a known decoder (darknet, v5, v7, v8, e2e, picodet, yolox)", decoder));
  }
  if (o.layout == OutputLayout::kAuto) r.Fail("decoder", "must name the decoder, not auto");
  if (has_onnx && o.layout == OutputLayout::kDarknet) r.Fail("decoder", "darknet needs a \"darknet\" model entry");
  if (!has_onnx && o.layout != OutputLayout::kDarknet) r.Fail("decoder", "a darknet model is decoded by \"darknet\"");

  static const json kEmpty = json::object();
  const json* in = r.Find(j, "input");
  if (in && !in->is_object()) r.Fail("input", "must be an object");
  const json& input = in ? *in : kEmpty;
  const int w = r.Integer(input, "width", "input.width", 0, 32, kMaxInputSide);
  const int h = r.Integer(input, "height", "input.height", w, 32, kMaxInputSide);
  if (w % 32 || h % 32) r.Fail("input.width", fmt::format("and height must be multiples of 32, got {}x{}", w, h));
  o.input_size = o.described_input_size = {w, h};
  const std::string resize = r.String(input, "resize", "input.resize", false);
  if (resize.empty()) o.resize = ResizeMode::kAuto;
  else if (resize == "stretch") o.resize = ResizeMode::kStretch;
  else if (resize == "letterbox") o.resize = ResizeMode::kLetterbox;
  else if (resize == "letterbox_top_left") o.resize = ResizeMode::kLetterboxTopLeft;
  else r.Fail("input.resize", fmt::format("must be stretch, letterbox or letterbox_top_left, got \"{}\"", resize));
  o.normalisation.interpolation = ParseInterpolation(r.String(input, "interpolation", "input.interpolation", false), r);
  const std::string channels = r.String(input, "channels", "input.channels", false);
  if (!channels.empty() && channels != "rgb" && channels != "bgr")
    r.Fail("input.channels", fmt::format("must be rgb or bgr, got \"{}\"", channels));
  o.normalisation.swap_rb = channels != "bgr";
  o.normalisation.scale = r.Number(input, "scale", "input.scale", 1.0 / 255.0, 1e-9, 1e9);
  o.normalisation.mean = r.Triple(input, "mean", "input.mean", {0, 0, 0}, false);
  o.normalisation.std = r.Triple(input, "std", "input.std", {1, 1, 1}, true);
  o.normalisation.pad_value = r.Number(input, "pad_value", "input.pad_value", 114, 0, 255);

  if (const json* s = r.Find(j, "strides")) {
    if (!s->is_array() || s->empty() || s->size() > 8) r.Fail("strides", "must be an array of 1 to 8 integers");
    for (const json& v : *s) {
      if (!v.is_number_integer() || v.get<std::int64_t>() < 1 || v.get<std::int64_t>() > 1024)
        r.Fail("strides", "values must be integers in [1, 1024]");
      o.strides.push_back(v.get<int>());
    }
  }
  o.reg_max = r.Integer(j, "reg_max", "reg_max", 7, 1, 64);
  const std::string classes = r.String(j, "classes", "classes", false);
  if (!classes.empty() && classes != "coco80") r.Fail("classes", fmt::format("must be \"coco80\", got \"{}\"", classes));
  o.names = r.File(dir, j, "names", "names", false);
  if (!classes.empty() && !o.names.empty()) r.Fail("names", "and \"classes\" cannot both be given");
  const int nc = r.Integer(j, "num_classes", "num_classes", 0, 1, 100000);
  o.conf_threshold = static_cast<float>(r.Number(j, "score_threshold", "score_threshold", 0.25, 0, 1));
  (void)r.String(j, "license", "license", false);
  r.RequireFiles();
  if (nc > 0) {
    const size_t have = o.names.empty() ? 80 : ReadClassNames(o.names).size();
    if (static_cast<size_t>(nc) != have)
      r.Fail("num_classes", fmt::format("is {} but the class list has {}", nc, have));
  }
  return o;
}

bool ApplyFittedThresholds(DetectorOptions& o, const ClassConfig& config) {
  auto it = config.score_thresholds.find(o.model_name);
  if (o.model_name.empty() || it == config.score_thresholds.end() || o.input_size != o.described_input_size) return false;
  const std::vector<eval::CocoCategory> model_classes = ModelClasses(o);
  const ModelThresholds& t = it->second;
  const float fallback = t.default_threshold >= 0 ? t.default_threshold : o.conf_threshold;
  o.class_thresholds.assign(model_classes.size(), fallback);
  for (size_t i = 0; i < model_classes.size(); ++i)
    if (auto c = t.per_class.find(model_classes[i].id); c != t.per_class.end()) o.class_thresholds[i] = c->second;
  o.conf_threshold = fallback;
  return true;
}

}  // namespace vitrine::detect
