// `vitrine stereo`: S-ELAS disparity of a rectified (or --calib rectified) stereo pair.
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "commands.h"
#include "vitrine/core/colormap.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/stereo/s_elas.h"

namespace vitrine::app {
namespace {

struct StereoArgs {
  std::string left, right, output, right_output, preview, calib, params;
  std::string preset = "dense";
  int max_disp = -1, min_disp = -1, threads = 0;
  std::vector<std::string> sets;
  bool list_params = false;
};

cv::Mat Rectify(const cv::Mat& image, const StereoCalibration& c, bool left, const std::string& name) {
  if (image.size() != c.image_size)
    throw InputError(name, fmt::format("image is {}x{} but the calibration is for {}x{}", image.cols, image.rows,
                                       c.image_size.width, c.image_size.height));
  cv::Mat mx, my, out;
  cv::initUndistortRectifyMap(left ? c.K1 : c.K2, left ? c.D1 : c.D2, left ? c.R1 : c.R2, left ? c.P1 : c.P2,
                              c.image_size, CV_32FC1, mx, my);
  cv::remap(image, out, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

void RunStereo(const StereoArgs& a) {
  stereo::SElasOptions options = stereo::SElasPreset(a.preset);
  if (!a.params.empty()) stereo::LoadParamsYaml(a.params, options);
  if (a.max_disp > 0) options.disp_max = a.max_disp - 1;
  if (a.min_disp >= 0) options.disp_min = a.min_disp;
  if (a.threads > 0) options.threads = a.threads;
  for (const auto& s : a.sets) stereo::SetParamAssignment(options, s);
  if (!a.right_output.empty()) options.compute_right = true;
  if (a.list_params) {
    for (const auto& p : stereo::ListParams(options)) std::printf("%-32s %-6s %s\n", p.name.c_str(), p.type.c_str(), p.value.c_str());
    return;
  }
  if (a.left.empty() || a.right.empty() || a.output.empty())
    throw OptionsError("vitrine stereo needs LEFT, RIGHT and -o OUTPUT (or --list-params)");
  options.Check();

  cv::Mat left = ReadImage(a.left, cv::IMREAD_COLOR);
  cv::Mat right = ReadImage(a.right, cv::IMREAD_COLOR);
  if (!a.calib.empty()) {
    const StereoCalibration calib = LoadStereoCalibration(a.calib);
    if (!calib.HasRectification()) throw InputError(a.calib, "has no rectification (R1, R2, P1, P2)");
    left = Rectify(left, calib, true, a.left);
    right = Rectify(right, calib, false, a.right);
    spdlog::info("rectified both views with {}", a.calib);
  }
  if (left.size() != right.size())
    throw InputError(a.right, fmt::format("is {}x{} but the left image is {}x{}", right.cols, right.rows, left.cols, left.rows));
  stereo::CheckSElasInputs(left, right, options, a.left, a.right);

  const auto t0 = std::chrono::steady_clock::now();
  const stereo::SElasResult result = stereo::ComputeSElas(left, right, options);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

  WriteDisparity(a.output, result.left);
  if (!a.right_output.empty()) WriteDisparity(a.right_output, result.right);
  if (!a.preview.empty()) {
    ColormapOptions cm;
    cm.min_value = options.disp_min;
    cm.max_value = options.disp_max;
    cm.unit = "px disparity";
    WriteImage(a.preview, ColorizeScalarField(result.left, cm));
  }
  std::string stages;
  for (const auto& [name, t] : result.stage_ms) stages += fmt::format(" {} {:.1f},", name, t);
  if (!stages.empty()) stages.pop_back();
  const std::string setup = a.params.empty() ? a.preset : fmt::format("{} + {}", a.preset, a.params);
  spdlog::info("{}x{}, disparities {}..{}, {}: {} supports, density {:.1f} %, {:.0f} ms ({:.2f} Mpix/s)", left.cols,
               left.rows, options.disp_min, options.disp_max, setup, result.supports.size(), 100 * result.Density(), ms,
               left.total() / (ms * 1e3));
  spdlog::debug("stages (ms):{}", stages);
  spdlog::info("wrote {}", a.output);
}

}  // namespace

void RegisterStereoCommands(CLI::App& app) {
  auto args = std::make_shared<StereoArgs>();
  CLI::App* cmd = app.add_subcommand("stereo", "Dense disparity of a stereo pair with S-ELAS (left image's disparity, +inf = none)");
  cmd->add_option("left", args->left, "Left image (rectified unless --calib)");
  cmd->add_option("right", args->right, "Right image");
  cmd->add_option("-o,--output", args->output, "Disparity output (.pfm float, inf = invalid; .png uint16 = d*256)");
  cmd->add_option("--right-output", args->right_output, "Also write the right image's disparity");
  cmd->add_option("--max-disp", args->max_disp, "Number of disparities searched: 0..N-1 (default 128)")->check(CLI::Range(2, 1024));
  cmd->add_option("--min-disp", args->min_disp, "Smallest disparity searched (default 0)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--preset", args->preset, "dense (= middlebury, 100 % density) or robotics (sparse, confident pixels)")
      ->check(CLI::IsMember({"dense", "middlebury", "robotics"}));
  cmd->add_option("--preview", args->preview, "Colour-mapped preview PNG with a legend");
  cmd->add_option("--calib", args->calib, "Stereo calibration YAML: rectify both images first");
  cmd->add_option("--params", args->params, "YAML file of parameters (name: value; a 'preset: NAME' key replaces --preset)");
  cmd->add_option("--set", args->sets, "Override a parameter: name=value (repeatable; see --list-params)");
  cmd->add_option("--threads", args->threads, "Worker threads (default: all cores)")->check(CLI::NonNegativeNumber);
  cmd->add_flag("--list-params", args->list_params, "Print every parameter with its value for the chosen preset and exit");
  cmd->callback([args] { RunStereo(*args); });
}

}  // namespace vitrine::app
