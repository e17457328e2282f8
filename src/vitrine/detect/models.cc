#include "vitrine/detect/models.h"

#include <fmt/format.h>

#include <cstdlib>
#include <optional>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/model_description.h"

namespace vitrine::detect {

namespace fs = std::filesystem;

fs::path DefaultModelDir() {
  if (const char* env = std::getenv("VITRINE_MODEL_DIR"); env && *env) return env;
  return fs::path(VITRINE_SOURCE_DIR) / "data" / "models";
}

DetectorOptions DefaultModelOptions() { return ReadModelDescription(DefaultModelDir() / "yolox-nano"); }

DetectorOptions FastModelOptions() { return ReadModelDescription(DefaultModelDir() / "yolo-fastest-1.1"); }

namespace {

// The description beside an ONNX file that names it, if any.
std::optional<fs::path> DescriptionBeside(const fs::path& onnx) {
  std::error_code ec;
  fs::path stem_json = onnx;
  stem_json.replace_extension(".json");
  if (fs::is_regular_file(stem_json, ec)) return stem_json;
  const fs::path folder_json = onnx.parent_path() / "model.json";
  if (!fs::is_regular_file(folder_json, ec) || fs::file_size(folder_json, ec) > (1 << 20)) return std::nullopt;
  try {
    const auto j = nlohmann::json::parse(ReadFile(folder_json));
    if (j.is_object() && j.contains("onnx") && j["onnx"].is_string() &&
        fs::path(j["onnx"].get<std::string>()).filename() == onnx.filename())
      return folder_json;
  } catch (const nlohmann::json::exception&) {
    // Not a description of this file: decode by shape.
  }
  return std::nullopt;
}

}  // namespace

DetectorOptions ResolveModel(const std::string& model, const std::string& weights, const std::string& onnx) {
  if (!onnx.empty()) {
    if (!model.empty() || !weights.empty()) throw OptionsError("give --onnx or --model (with --weights for a .cfg), not both");
    RequireReadableFile(onnx);
    if (auto d = DescriptionBeside(onnx)) {
      DetectorOptions o = ReadModelDescription(*d);
      o.onnx = onnx;
      return o;
    }
    DetectorOptions o;
    o.onnx = onnx;
    return o;
  }
  if (model.empty()) {
    if (!weights.empty()) throw OptionsError("--weights needs --model CFG");
    return DefaultModelOptions();
  }
  if (IsModelDescription(model)) {
    if (!weights.empty()) throw OptionsError("--weights goes with a Darknet --model .cfg, not with a model description");
    return ReadModelDescription(model);
  }
  if (weights.empty()) throw OptionsError(fmt::format("--model {} is not a description (.json or a folder with model.json): a Darknet .cfg needs --weights", model));
  DetectorOptions o;
  o.darknet_cfg = model;
  o.darknet_weights = weights;
  return o;
}

}  // namespace vitrine::detect
