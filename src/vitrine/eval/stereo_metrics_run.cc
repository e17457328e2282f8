#include "vitrine/eval/stereo_metrics_run.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/eval/stereo_metrics_render.h"

namespace vitrine::eval {
namespace {

// Scene and method names become file names: keep them to a safe alphabet.
std::string FileSafe(const std::string& s) {
  std::string out = s;
  for (char& c : out) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  return out;
}

std::string Num(double v, int decimals) { return std::isnan(v) ? "-" : fmt::format("{:.{}f}", v, decimals); }
std::string CsvNum(double v, int decimals) { return std::isnan(v) ? "" : fmt::format("{:.{}f}", v, decimals); }

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

void StereoMethodRegistry::Add(const std::string& name, const std::string& description, StereoMatcherFn matcher) {
  if (name.empty()) throw Error("StereoMethodRegistry: empty method name");
  if (!matcher) throw Error(fmt::format("StereoMethodRegistry: method '{}' has no matcher", name));
  if (Find(name)) throw Error(fmt::format("StereoMethodRegistry: method '{}' registered twice", name));
  entries_.push_back({name, description, std::move(matcher)});
}

const StereoMatcherFn* StereoMethodRegistry::Find(const std::string& name) const {
  for (const Entry& e : entries_) {
    if (e.name == name) return &e.matcher;
  }
  return nullptr;
}

std::vector<std::string> StereoMethodRegistry::Names() const {
  std::vector<std::string> names;
  for (const Entry& e : entries_) names.push_back(e.name);
  return names;
}

std::string StereoMethodRegistry::Describe() const {
  std::string out;
  for (const Entry& e : entries_) out += fmt::format("  {}: {}\n", e.name, e.description);
  return out;
}

StereoEvalMethod ParsePrecomputedMethod(const std::string& spec) {
  const auto eq = spec.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size()) {
    throw OptionsError(fmt::format("--disp '{}': expected NAME=PATH_PATTERN, e.g. mine=out/{{scene}}/disp.pfm", spec));
  }
  StereoEvalMethod m;
  m.name = spec.substr(0, eq);
  m.disparity_pattern = spec.substr(eq + 1);
  return m;
}

fs::path ExpandDisparityPattern(const std::string& pattern, const std::string& scene) {
  std::string out = pattern;
  const std::string key = "{scene}";
  for (auto pos = out.find(key); pos != std::string::npos; pos = out.find(key, pos + scene.size())) {
    out.replace(pos, key.size(), scene);
  }
  return fs::path(out);
}

void StereoEvalOptions::Check() const {
  ProblemList problems("stereo evaluation options");
  problems.Require(std::isfinite(error_map_threshold_px) && error_map_threshold_px > 0, "--error-threshold must be > 0");
  problems.Require(repeat >= 1 && repeat <= 1000, fmt::format("--repeat must be in [1, 1000], got {}", repeat));
  problems.ThrowIfAny();
  metrics.Check();
}

StereoEvalResult RunStereoEvaluation(const std::vector<fs::path>& scene_dirs,
                                     const std::vector<StereoEvalMethod>& methods, const StereoEvalOptions& options) {
  options.Check();
  if (scene_dirs.empty()) throw OptionsError("stereo evaluation: no scenes");
  if (methods.empty()) throw OptionsError("stereo evaluation: no methods");
  for (std::size_t i = 0; i < methods.size(); ++i) {
    if (methods[i].name.empty()) throw OptionsError("stereo evaluation: a method has no name");
    if (!methods[i].matcher && methods[i].disparity_pattern.empty()) {
      throw OptionsError(fmt::format("stereo evaluation: method '{}' has neither matcher nor files", methods[i].name));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (methods[j].name == methods[i].name) {
        throw OptionsError(fmt::format("stereo evaluation: method '{}' given twice", methods[i].name));
      }
    }
  }
  if (!options.error_map_dir.empty()) EnsureDirectory(options.error_map_dir);
  if (!options.save_disparity_dir.empty()) EnsureDirectory(options.save_disparity_dir);

  StereoEvalResult result;
  std::vector<std::vector<StereoMetrics>> per_method(methods.size());
  std::vector<std::vector<double>> times(methods.size());
  std::optional<Progress> progress;
  if (options.progress) progress.emplace("eval stereo", scene_dirs.size() * methods.size());
  for (const fs::path& dir : scene_dirs) {
    const StereoScene scene = ReadStereoScene(dir);
    const cv::Mat mask = scene.EvaluationMask();
    const std::string scene_file = FileSafe(scene.name);
    if (!options.error_map_dir.empty()) {
      WriteImage(options.error_map_dir / (scene_file + "_gt.png"), RenderDisparityPreview(scene.gt, scene.max_disp));
    }
    for (std::size_t mi = 0; mi < methods.size(); ++mi) {
      const StereoEvalMethod& method = methods[mi];
      StereoEvalRow row;
      row.scene = scene.name;
      row.method = method.name;
      row.mask = scene.MaskName();
      row.width = scene.left.cols;
      row.height = scene.left.rows;
      row.max_disp = scene.max_disp;
      cv::Mat disp;
      if (method.matcher) {
        std::vector<double> run_ms;
        for (int k = 0; k < options.repeat; ++k) {
          const auto t0 = std::chrono::steady_clock::now();
          try {
            disp = method.matcher(scene.left, scene.right, scene.max_disp);
          } catch (const InputError& e) {  // the matcher knows its images only by role ("left image")
            throw InputError(scene.dir.string(), fmt::format("method '{}': {}", method.name, e.what()));
          }
          run_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
        }
        row.time_ms = Median(run_ms);
        times[mi].push_back(row.time_ms);
        if (disp.type() != CV_32FC1 || disp.size() != scene.left.size()) {
          throw Error(fmt::format("method '{}' on {}: returned a {}x{} map of type {}, expected CV_32FC1 {}x{}",
                                  method.name, scene.name, disp.cols, disp.rows, disp.type(), scene.left.cols,
                                  scene.left.rows));
        }
      } else {
        const fs::path file = ExpandDisparityPattern(method.disparity_pattern, scene.name);
        disp = ReadDisparity(file);
        if (disp.size() != scene.left.size()) {
          throw InputError(file.string(), fmt::format("disparity is {}x{}, scene {} is {}x{}", disp.cols, disp.rows,
                                                      scene.name, scene.left.cols, scene.left.rows));
        }
      }
      row.metrics = ComputeStereoMetrics(disp, scene.gt, mask, options.metrics);
      per_method[mi].push_back(row.metrics);
      const std::string stem = scene_file + "_" + FileSafe(method.name);
      if (!options.save_disparity_dir.empty()) WriteDisparity(options.save_disparity_dir / (stem + ".pfm"), disp);
      if (!options.error_map_dir.empty()) {
        ErrorMapOptions em;
        em.bad_threshold_px = options.error_map_threshold_px;
        // The swatch row adds the shares of bad and missing pixels at this threshold.
        em.title = fmt::format("{} / {}: bad-2 {:.2f} %, avgerr {:.3f} px, density {:.1f} %", scene.name,
                               method.name, row.metrics.Bad(2.0), row.metrics.avg_err_px, row.metrics.density_pct);
        WriteImage(options.error_map_dir / (stem + "_error.png"),
                   RenderErrorMap(disp, scene.gt, mask, scene.left, em));
        WriteImage(options.error_map_dir / (stem + "_disp.png"), RenderDisparityPreview(disp, scene.max_disp));
      }
      spdlog::debug("{} / {}: bad-2 {:.2f} %, density {:.1f} %, {:.1f} ms", scene.name, method.name,
                    row.metrics.Bad(2.0), row.metrics.density_pct, row.time_ms);
      result.rows.push_back(std::move(row));
      if (progress) progress->Advance();
    }
  }
  if (progress) progress->Finish();
  for (std::size_t mi = 0; mi < methods.size(); ++mi) {
    StereoEvalRow mean;
    mean.scene = "mean";
    mean.method = methods[mi].name;
    mean.mask = "-";
    mean.metrics = MeanStereoMetrics(per_method[mi]);
    if (!times[mi].empty()) {
      double sum = 0;
      for (double t : times[mi]) sum += t;
      mean.time_ms = sum / static_cast<double>(times[mi].size());
    }
    result.means.push_back(std::move(mean));
  }
  return result;
}

std::string FormatStereoEvalTable(const StereoEvalResult& result) {
  std::size_t scene_w = 5, method_w = 6;
  auto widen = [&](const StereoEvalRow& r) {
    scene_w = std::max(scene_w, r.scene.size());
    method_w = std::max(method_w, r.method.size());
  };
  for (const auto& r : result.rows) widen(r);
  for (const auto& r : result.means) widen(r);
  std::string out = fmt::format("{:<{}}  {:<{}}  {:<6}  {:>8} {:>8} {:>8} {:>8}  {:>8} {:>8} {:>8}  {:>8}  {:>9}\n",
                                "scene", scene_w, "method", method_w, "mask", "bad-0.5", "bad-1", "bad-2", "bad-3",
                                "avgerr", "rms", "D1 %", "dens %", "time ms");
  auto line = [&](const StereoEvalRow& r) {
    const StereoMetrics& m = r.metrics;
    out += fmt::format("{:<{}}  {:<{}}  {:<6}  {:>8} {:>8} {:>8} {:>8}  {:>8} {:>8} {:>8}  {:>8}  {:>9}\n", r.scene,
                       scene_w, r.method, method_w, r.mask, Num(m.bad_pct[0], 2), Num(m.bad_pct[1], 2),
                       Num(m.bad_pct[2], 2), Num(m.bad_pct[3], 2), Num(m.avg_err_px, 3), Num(m.rms_px, 3),
                       Num(m.d1_pct, 2), Num(m.density_pct, 1), Num(r.time_ms, 1));
  };
  std::string previous_scene;
  for (const auto& r : result.rows) {
    if (!previous_scene.empty() && r.scene != previous_scene && result.means.size() > 1) out += "\n";
    previous_scene = r.scene;
    line(r);
  }
  if (!result.means.empty()) {
    out += std::string(scene_w + method_w + 92, '-') + "\n";
    for (const auto& r : result.means) line(r);
  }
  return out;
}

std::string FormatStereoEvalCsv(const StereoEvalResult& result) {
  std::string out =
      "scene,method,mask,width,height,max_disp,bad_0.5,bad_1,bad_2,bad_3,avgerr_px,rms_px,d1_pct,density_pct,time_ms,"
      "mask_pixels\n";
  auto line = [&](const StereoEvalRow& r) {
    const StereoMetrics& m = r.metrics;
    const bool mean = r.width == 0;  // "mean" rows have no size
    out += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", CsvField(r.scene), CsvField(r.method),
                       mean ? "" : r.mask, mean ? "" : std::to_string(r.width), mean ? "" : std::to_string(r.height),
                       mean ? "" : std::to_string(r.max_disp), CsvNum(m.bad_pct[0], 4), CsvNum(m.bad_pct[1], 4),
                       CsvNum(m.bad_pct[2], 4), CsvNum(m.bad_pct[3], 4), CsvNum(m.avg_err_px, 5),
                       CsvNum(m.rms_px, 5), CsvNum(m.d1_pct, 4), CsvNum(m.density_pct, 4), CsvNum(r.time_ms, 3),
                       m.mask_pixels);
  };
  for (const auto& r : result.rows) line(r);
  for (const auto& r : result.means) line(r);
  return out;
}

}  // namespace vitrine::eval
