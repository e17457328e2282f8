// `vitrine eval stereo DIR...`: S-ELAS and OpenCV's matchers (or precomputed
// disparities) on scenes with ground truth; table, CSV and error maps.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <sstream>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/eval/stereo_metrics_run.h"
#include "vitrine/stereo/opencv_matchers.h"
#include "vitrine/stereo/s_elas.h"

namespace vitrine::app {
namespace {

struct EvalStereoArgs {
  std::vector<std::string> inputs;
  std::string methods;
  std::vector<std::string> precomputed;
  std::string preset = "dense";
  std::vector<std::string> elas_set;
  std::string elas_params;
  std::string csv;
  std::string error_maps;
  std::string save_disp;
  double error_threshold = 2.0;
  int repeat = 1;
  int threads = 0;
  bool list = false;
};

// Every method `vitrine eval stereo` can run, by name. S-ELAS appears as "s-elas"
// (with --preset) and "s-elas:<preset>" for each preset, so presets compare side by side.
eval::StereoMethodRegistry BuildRegistry(const EvalStereoArgs& a) {
  eval::StereoMethodRegistry reg;
  auto elas_options = [a](const std::string& preset) {
    stereo::SElasOptions o = stereo::SElasPreset(preset);
    if (!a.elas_params.empty()) stereo::LoadParamsYaml(a.elas_params, o);
    for (const std::string& s : a.elas_set) stereo::SetParamAssignment(o, s);
    if (a.threads > 0) o.threads = a.threads;
    return o;
  };
  auto elas = [elas_options](const std::string& preset) {
    const stereo::SElasOptions base = elas_options(preset);  // parse errors surface before any work
    base.Check();
    return [base](const cv::Mat& left, const cv::Mat& right, int max_disp) {
      stereo::SElasOptions o = base;
      o.disp_min = 0;
      o.disp_max = max_disp - 1;  // S-ELAS' bound is inclusive
      stereo::SElasResult r = stereo::ComputeSElas(left, right, o);
      for (const std::string& w : r.warnings) spdlog::warn("s-elas: {}", w);
      return cv::Mat(r.left);
    };
  };
  reg.Add("s-elas", fmt::format("Vitrine's S-ELAS, preset from --preset ({})", a.preset), elas(a.preset));
  for (const std::string& p : stereo::SElasPresetNames()) {
    reg.Add("s-elas:" + p, fmt::format("S-ELAS with the {} preset", p), elas(p));
  }
  reg.Add("sgbm", "OpenCV StereoSGBM MODE_SGBM (BASELINES.md settings)",
          [](const cv::Mat& l, const cv::Mat& r, int max_disp) {
            stereo::SgbmOptions o;
            o.max_disp = max_disp;
            return stereo::ComputeSgbmDisparity(l, r, o);
          });
  reg.Add("sgbm3way", "OpenCV StereoSGBM MODE_SGBM_3WAY (BASELINES.md settings)",
          [](const cv::Mat& l, const cv::Mat& r, int max_disp) {
            stereo::SgbmOptions o;
            o.mode = stereo::SgbmOptions::Mode::kThreeWay;
            o.max_disp = max_disp;
            return stereo::ComputeSgbmDisparity(l, r, o);
          });
  reg.Add("bm", "OpenCV StereoBM (block 9, uniqueness 10, speckle 100/32, disp12MaxDiff 1)",
          [](const cv::Mat& l, const cv::Mat& r, int max_disp) {
            stereo::BmOptions o;
            o.max_disp = max_disp;
            return stereo::ComputeBmDisparity(l, r, o);
          });
  return reg;
}

void Run(const EvalStereoArgs& a) {
  const eval::StereoMethodRegistry reg = BuildRegistry(a);
  if (a.list) {
    fmt::print("{}", reg.Describe());
    return;
  }
  if (a.inputs.empty()) throw OptionsError("eval stereo: give at least one scene folder (or --list)");
  std::vector<eval::StereoEvalMethod> methods;
  // Without --method, --disp alone evaluates only the given files.
  const std::string method_list =
      !a.methods.empty() ? a.methods : (a.precomputed.empty() ? "s-elas,sgbm,sgbm3way,bm" : "");
  for (const std::string& name : SplitList(method_list)) {
    const eval::StereoMatcherFn* fn = reg.Find(name);
    if (!fn) throw OptionsError(fmt::format("eval stereo: unknown method '{}'; known:\n{}", name, reg.Describe()));
    methods.push_back({name, *fn, {}});
  }
  for (const std::string& spec : a.precomputed) methods.push_back(eval::ParsePrecomputedMethod(spec));
  if (methods.empty()) throw OptionsError("eval stereo: no method (use --method and/or --disp)");
  if (a.threads < 0 || a.threads > 1024) throw OptionsError(fmt::format("--threads must be in [0, 1024], got {}", a.threads));
  if (a.threads > 0) cv::setNumThreads(a.threads);  // SGBM 3-way's stripes

  std::vector<fs::path> inputs(a.inputs.begin(), a.inputs.end());
  const std::vector<fs::path> scenes = eval::FindStereoScenes(inputs);
  eval::StereoEvalOptions options;
  options.error_map_dir = a.error_maps;
  options.save_disparity_dir = a.save_disp;
  options.error_map_threshold_px = a.error_threshold;
  options.repeat = a.repeat;
  spdlog::info("eval stereo: {} scene(s) x {} method(s)", scenes.size(), methods.size());
  const eval::StereoEvalResult result = eval::RunStereoEvaluation(scenes, methods, options);
  fmt::print("{}", eval::FormatStereoEvalTable(result));
  if (!a.csv.empty()) {
    WriteFileAtomically(a.csv, eval::FormatStereoEvalCsv(result));
    spdlog::info("wrote {}", a.csv);
  }
  if (!a.error_maps.empty()) spdlog::info("error maps and disparity previews in {}/", a.error_maps);
}

}  // namespace

void RegisterEvalStereoCommand(CLI::App& app) {
  CLI::App* eval_cmd = GetOrAddSubcommand(app, "eval", "Evaluate results against ground truth");
  auto a = std::make_shared<EvalStereoArgs>();
  CLI::App* cmd = eval_cmd->add_subcommand(
      "stereo",
      "Disparity accuracy (bad-0.5/1/2/3, avgerr, RMS, KITTI D1, density, time) of S-ELAS and OpenCV's matchers, "
      "or of precomputed disparities, on scene folders with ground truth (layout of ../shared/data/stereo)");
  cmd->add_option("scenes", a->inputs, "Scene folders, or folders holding scene folders (each with meta.json)");
  cmd->add_option("-m,--method", a->methods,
                  "Comma-separated methods to run: s-elas, s-elas:<preset>, sgbm, sgbm3way, bm "
                  "(default: s-elas,sgbm,sgbm3way,bm; none when only --disp is given)");
  cmd->add_option("--disp", a->precomputed,
                  "Also evaluate precomputed disparities NAME=PATTERN, {scene} replaced by the scene folder name "
                  "(.pfm, or .png = value*256 with 0 = none); repeatable")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->add_option("--preset", a->preset, "S-ELAS preset for method s-elas: robotics, dense or middlebury")
      ->capture_default_str();
  cmd->add_option("--set", a->elas_set, "S-ELAS parameter override NAME=VALUE (applies to every s-elas method); repeatable")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->add_option("--params", a->elas_params, "S-ELAS parameters from a YAML file (applied before --set)");
  cmd->add_option("--csv", a->csv, "Write the table as CSV here");
  cmd->add_option("--error-maps", a->error_maps,
                  "Write <scene>_<method>_error.png (|d - gt|, bad pixels red), _disp.png and <scene>_gt.png here");
  cmd->add_option("--error-threshold", a->error_threshold, "Error maps: errors above this (px) are drawn as bad")
      ->capture_default_str();
  cmd->add_option("--save-disp", a->save_disp, "Write each computed disparity as <scene>_<method>.pfm here");
  cmd->add_option("--repeat", a->repeat, "Runs per method and scene; the median time is reported")->capture_default_str();
  cmd->add_option("--threads", a->threads, "Threads for S-ELAS and OpenCV (0 = default: all cores)")->capture_default_str();
  cmd->add_flag("--list", a->list, "List the methods and exit");
  cmd->callback([a] { Run(*a); });
}

}  // namespace vitrine::app
