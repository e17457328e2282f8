#include "vitrine/eval/stereo_dataset.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine::eval {
namespace {

constexpr float kNoGt = std::numeric_limits<float>::infinity();
using nlohmann::json;

std::string Describe(const json& v) { return v.dump(); }

// Optional string field; a present non-string, non-null value is an error.
std::optional<std::string> OptionalString(const json& meta, const char* key, const fs::path& meta_path) {
  auto it = meta.find(key);
  if (it == meta.end() || it->is_null()) return std::nullopt;
  if (!it->is_string() || it->get<std::string>().empty()) {
    throw InputError(meta_path.string(), fmt::format("\"{}\" must be a non-empty file name, got {}", key, Describe(*it)));
  }
  return it->get<std::string>();
}

std::optional<double> OptionalNumber(const json& meta, const char* key, const fs::path& meta_path) {
  auto it = meta.find(key);
  if (it == meta.end() || it->is_null()) return std::nullopt;
  if (!it->is_number()) {
    throw InputError(meta_path.string(), fmt::format("\"{}\" must be a number, got {}", key, Describe(*it)));
  }
  return it->get<double>();
}

// gt_invalid is 0 (PNG) or "inf" (PFM), possibly another number.
std::optional<double> OptionalInvalidValue(const json& meta, const fs::path& meta_path) {
  auto it = meta.find("gt_invalid");
  if (it == meta.end() || it->is_null()) return std::nullopt;
  if (it->is_number()) return it->get<double>();
  if (it->is_string()) {
    std::string s = it->get<std::string>();
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
    if (s == "inf" || s == "+inf" || s == "infinity") return std::numeric_limits<double>::infinity();
    if (s == "nan") return std::numeric_limits<double>::quiet_NaN();
  }
  throw InputError(meta_path.string(),
                   fmt::format("\"gt_invalid\" must be a number or \"inf\", got {}", Describe(*it)));
}

// A file named in meta.json: it must lie in the scene folder and exist.
fs::path SceneFile(const fs::path& dir, const std::string& name, const fs::path& meta_path, const char* key) {
  const fs::path p = dir / name;
  if (!fs::exists(p)) {
    throw InputError(p.string(), fmt::format("missing (named by \"{}\" in {})", key, meta_path.string()));
  }
  RequireReadableFile(p);
  return p;
}

bool IsPfm(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".pfm";
}

cv::Mat ReadSceneImage(const fs::path& path) {
  cv::Mat img = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (img.depth() != CV_8U && img.depth() != CV_16U) {
    throw InputError(path.string(), "stereo images must be 8- or 16-bit");
  }
  if (img.channels() == 4) {
    cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
  } else if (img.channels() != 1 && img.channels() != 3) {
    throw InputError(path.string(), fmt::format("unsupported channel count {}", img.channels()));
  }
  return img;
}

void RequireSize(const cv::Mat& image, cv::Size expected, const fs::path& path, const std::string& reference) {
  if (image.size() != expected) {
    throw InputError(path.string(), fmt::format("size {}x{} differs from {} ({}x{})", image.cols, image.rows,
                                                reference, expected.width, expected.height));
  }
}

fs::path SceneFolderName(const fs::path& dir) {
  fs::path d = dir.lexically_normal();
  if (d.filename().empty()) d = d.parent_path();
  if (d.filename().empty() || d.filename() == ".") d = fs::absolute(d).lexically_normal();
  if (d.filename().empty()) d = d.parent_path();
  return d.filename();
}

}  // namespace

cv::Mat StereoScene::EvaluationMask() const {
  cv::Mat mask = (gt == gt) & (gt != kNoGt);  // finite GT (GT is never -inf)
  if (!nonocc.empty()) mask &= (nonocc == 255);
  return mask;
}

cv::Mat ReadGroundTruthDisparity(const fs::path& path, double gt_scale, double invalid) {
  if (!(gt_scale > 0) || !std::isfinite(gt_scale)) {
    throw InputError(path.string(), fmt::format("gt_scale must be a positive number, got {}", gt_scale));
  }
  cv::Mat stored;
  if (IsPfm(path)) {
    stored = ReadPfm(path);
    if (stored.channels() != 1) throw InputError(path.string(), "GT PFM must have one channel (Pf)");
  } else {
    const cv::Mat raw = ReadImage(path, cv::IMREAD_UNCHANGED);
    if (raw.channels() != 1) {
      throw InputError(path.string(), fmt::format("GT image must have one channel, has {}", raw.channels()));
    }
    if (raw.depth() != CV_8U && raw.depth() != CV_16U) {
      throw InputError(path.string(), "GT image must be 8- or 16-bit");
    }
    raw.convertTo(stored, CV_32F);
  }
  const bool invalid_is_nan = std::isnan(invalid);
  const auto invalid_f = static_cast<float>(invalid);
  const auto inv_scale = static_cast<float>(1.0 / gt_scale);
  cv::Mat gt(stored.size(), CV_32FC1);
  for (int r = 0; r < stored.rows; ++r) {
    const float* src = stored.ptr<float>(r);
    float* dst = gt.ptr<float>(r);
    for (int c = 0; c < stored.cols; ++c) {
      const float v = src[c];
      if (!std::isfinite(v) || (!invalid_is_nan && v == invalid_f)) {
        dst[c] = kNoGt;
        continue;
      }
      if (v < 0) {
        throw InputError(path.string(), fmt::format("negative disparity {} at x={}, y={}", v, c, r));
      }
      dst[c] = v * inv_scale;
    }
  }
  return gt;
}

StereoScene ReadStereoScene(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "not a scene folder");
  const fs::path meta_path = dir / "meta.json";
  if (!fs::exists(meta_path)) throw InputError(meta_path.string(), "missing (every scene folder needs a meta.json)");
  json meta;
  try {
    meta = json::parse(ReadFile(meta_path));
  } catch (const json::exception& e) {  // parse_error, and out_of_range for numbers like 1e309
    throw InputError(meta_path.string(), fmt::format("malformed JSON ({})", e.what()));
  }
  if (!meta.is_object()) throw InputError(meta_path.string(), "must hold a JSON object");

  StereoScene scene;
  scene.dir = dir;
  scene.name = SceneFolderName(dir).string();
  if (auto it = meta.find("dataset"); it != meta.end() && it->is_string()) scene.dataset = it->get<std::string>();

  const fs::path left_path = SceneFile(dir, OptionalString(meta, "left", meta_path).value_or("left.png"), meta_path, "left");
  const fs::path right_path =
      SceneFile(dir, OptionalString(meta, "right", meta_path).value_or("right.png"), meta_path, "right");
  std::string gt_name;
  if (auto g = OptionalString(meta, "gt", meta_path)) {
    gt_name = *g;
  } else if (fs::exists(dir / "gt.pfm")) {
    gt_name = "gt.pfm";
  } else if (fs::exists(dir / "gt.png")) {
    gt_name = "gt.png";
  } else {
    throw InputError(meta_path.string(), "no \"gt\" entry and neither gt.pfm nor gt.png in the folder");
  }
  const fs::path gt_path = SceneFile(dir, gt_name, meta_path, "gt");
  const bool pfm = IsPfm(gt_path);

  const std::optional<double> scale = OptionalNumber(meta, "gt_scale", meta_path);
  if (!scale && !pfm) {
    throw InputError(meta_path.string(), "\"gt_scale\" is required for a PNG ground truth (stored value / scale = px)");
  }
  const double gt_scale = scale.value_or(1.0);
  if (!(gt_scale > 0)) throw InputError(meta_path.string(), fmt::format("\"gt_scale\" must be > 0, got {}", gt_scale));
  const double invalid =
      OptionalInvalidValue(meta, meta_path).value_or(pfm ? std::numeric_limits<double>::infinity() : 0.0);

  scene.left = ReadSceneImage(left_path);
  scene.right = ReadSceneImage(right_path);
  RequireSize(scene.right, scene.left.size(), right_path, "the left image");
  const auto width = OptionalNumber(meta, "width", meta_path), height = OptionalNumber(meta, "height", meta_path);
  if ((width && *width != scene.left.cols) || (height && *height != scene.left.rows)) {
    throw InputError(left_path.string(), fmt::format("size {}x{} differs from meta.json ({}x{})", scene.left.cols,
                                                     scene.left.rows, width.value_or(-1), height.value_or(-1)));
  }
  scene.gt = ReadGroundTruthDisparity(gt_path, gt_scale, invalid);
  RequireSize(scene.gt, scene.left.size(), gt_path, "the left image");

  // gt_right: named, explicitly null, or (key absent) gt_right.png/.pfm when present.
  std::optional<std::string> gt_right_name = OptionalString(meta, "gt_right", meta_path);
  if (!gt_right_name && !meta.contains("gt_right")) {
    for (const char* candidate : {"gt_right.pfm", "gt_right.png"}) {
      if (fs::exists(dir / candidate)) {
        gt_right_name = candidate;
        break;
      }
    }
  }
  if (gt_right_name) {
    const fs::path p = SceneFile(dir, *gt_right_name, meta_path, "gt_right");
    // Same encoding as gt, except that a PFM right GT next to a PNG left GT is plain floats.
    scene.gt_right = IsPfm(p) == pfm ? ReadGroundTruthDisparity(p, gt_scale, invalid)
                                     : ReadGroundTruthDisparity(p, IsPfm(p) ? 1.0 : gt_scale,
                                                                IsPfm(p) ? std::numeric_limits<double>::infinity() : 0.0);
    RequireSize(scene.gt_right, scene.left.size(), p, "the left image");
  }

  std::optional<std::string> mask_name = OptionalString(meta, "occlusion_mask", meta_path);
  if (!mask_name && !meta.contains("occlusion_mask") && fs::exists(dir / "nonocc.png")) mask_name = "nonocc.png";
  if (mask_name) {
    const fs::path p = SceneFile(dir, *mask_name, meta_path, "occlusion_mask");
    const cv::Mat m = ReadImage(p, cv::IMREAD_UNCHANGED);
    if (m.type() != CV_8UC1) throw InputError(p.string(), "mask must be an 8-bit single-channel image");
    RequireSize(m, scene.left.size(), p, "the left image");
    scene.nonocc = m == 255;
  }

  if (auto md = OptionalNumber(meta, "max_disp", meta_path)) {
    if (!(*md >= 1) || *md != std::floor(*md) || *md > kMaxSceneDisparities) {
      throw InputError(meta_path.string(),
                       fmt::format("\"max_disp\" must be an integer in [1, {}], got {}", kMaxSceneDisparities, *md));
    }
    scene.max_disp = static_cast<int>(*md);
  } else {
    double mx = 0;
    const cv::Mat valid = (scene.gt == scene.gt) & (scene.gt != kNoGt);
    if (cv::countNonZero(valid) > 0) cv::minMaxLoc(scene.gt, nullptr, &mx, nullptr, nullptr, valid);
    if (mx >= kMaxSceneDisparities) {
      throw InputError(gt_path.string(), fmt::format("largest disparity {} is beyond {} (and meta.json gives no "
                                                     "\"max_disp\")", mx, kMaxSceneDisparities));
    }
    scene.max_disp = static_cast<int>(std::floor(mx)) + 1;
    spdlog::warn("{}: no \"max_disp\"; using {} (largest GT disparity + 1)", meta_path.string(), scene.max_disp);
  }
  if (cv::countNonZero(scene.EvaluationMask()) == 0) {
    spdlog::warn("{}: no pixel has ground truth inside the evaluation mask", dir.string());
  }
  return scene;
}

std::vector<fs::path> FindStereoScenes(const std::vector<fs::path>& paths) {
  std::vector<fs::path> scenes;
  for (const fs::path& p : paths) {
    if (fs::is_regular_file(p) && p.filename() == "meta.json") {
      scenes.push_back(p.parent_path().empty() ? fs::path(".") : p.parent_path());
      continue;
    }
    if (!fs::is_directory(p)) throw InputError(p.string(), "not a folder (expected a scene or a folder of scenes)");
    if (fs::exists(p / "meta.json")) {
      scenes.push_back(p);
      continue;
    }
    std::vector<fs::path> found;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(p, ec)) {
      if (entry.is_directory() && fs::exists(entry.path() / "meta.json")) found.push_back(entry.path());
    }
    if (ec) throw InputError(p.string(), fmt::format("cannot list folder ({})", ec.message()));
    if (found.empty()) throw InputError(p.string(), "no meta.json here or in its sub-folders: not a stereo scene");
    std::sort(found.begin(), found.end(), [](const fs::path& a, const fs::path& b) {
      return NaturalLess(a.filename().string(), b.filename().string());
    });
    scenes.insert(scenes.end(), found.begin(), found.end());
  }
  return scenes;
}

}  // namespace vitrine::eval
