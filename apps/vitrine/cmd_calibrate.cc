// `vitrine calibrate`, `vitrine rectify`, `vitrine split`: stereo capture set-up.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <memory>

#include "commands.h"
#include "vitrine/calib/composite.h"
#include "vitrine/calib/rectifier.h"
#include "vitrine/calib/stereo_calibrator.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"

namespace vitrine::app {
namespace {

struct CompositeArgs {
  std::string layout = "side-by-side";
  int split_at = -1;
  bool swap = false;
  calib::CompositeOptions ToOptions() const {
    calib::CompositeOptions o;
    o.layout = calib::ParseCompositeLayout(layout);
    o.split_at = split_at;
    o.first_is_left = !swap;
    return o;
  }
};

void AddCompositeOptions(CLI::App* cmd, CompositeArgs& args) {
  cmd->add_option("--layout", args.layout, "Composite layout: side-by-side | top-bottom")->capture_default_str();
  cmd->add_option("--split-at", args.split_at, "Column (or row) where the second view starts; default: the middle");
}

struct InputArgs {
  std::vector<std::string> left, right, composite;
  CompositeArgs composite_args;

  std::vector<calib::StereoImagePair> Pairs() const {
    if (!composite.empty()) {
      if (!left.empty() || !right.empty()) throw OptionsError("give either --composite or --left/--right, not both");
      return calib::PairsFromComposites(ExpandFileList(composite), composite_args.ToOptions());
    }
    if (left.empty() || right.empty()) throw OptionsError("give --left and --right image lists (or --composite frames)");
    auto l = ExpandFileList(left), r = ExpandFileList(right);
    if (composite_args.swap) std::swap(l, r);
    return calib::PairsFromLists(l, r);
  }
};

void AddInputOptions(CLI::App* cmd, InputArgs& args) {
  cmd->add_option("--left", args.left, "Left images (files or quoted globs, e.g. 'L*.jpg')");
  cmd->add_option("--right", args.right, "Right images, same count and order as --left");
  cmd->add_option("--composite", args.composite, "Composite frames holding both views (side-by-side or top-bottom)");
  cmd->add_flag("--swap", args.composite_args.swap, "Exchange left and right (e.g. when the calibration reports a negative baseline)");
  AddCompositeOptions(cmd, args.composite_args);
}

}  // namespace

void RegisterCalibrateCommands(CLI::App& app) {
  // calibrate
  {
    struct Args {
      InputArgs input;
      std::string board = "9x6";
      double square = 0.025;
      std::string output = "calib.yaml";
      std::string report_json;
      calib::StereoCalibrationOptions options;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("calibrate", "Chessboard stereo calibration + Bouguet rectification -> calib.yaml");
    AddInputOptions(cmd, args->input);
    cmd->add_option("--board", args->board, "Inner corners COLSxROWS")->capture_default_str();
    cmd->add_option("--square", args->square, "Square size (its unit is the calibration's unit, e.g. metres)")->capture_default_str();
    cmd->add_option("-o,--output", args->output, "Calibration file (OpenCV FileStorage YAML)")->capture_default_str();
    cmd->add_option("--report", args->report_json, "Also write the report as JSON here");
    cmd->add_option("--min-views", args->options.min_views, "Fewest usable pairs")->capture_default_str();
    cmd->add_option("--alpha", args->options.rectify_alpha, "stereoRectify alpha (0 valid pixels only, 1 all, -1 default)")->capture_default_str();
    cmd->add_option("--subpix-window", args->options.detection.subpix_half_window, "cornerSubPix half window")->capture_default_str();
    cmd->add_flag("--rational", args->options.rational_model, "8-coefficient rational distortion (wide-angle lenses)");
    cmd->add_option("--max-view-rms", args->options.max_view_rms_px, "Drop pairs whose stereo reprojection RMS exceeds this (px) and recalibrate (0: keep all)")->capture_default_str();
    cmd->add_flag("!--free-intrinsics", args->options.fix_intrinsic, "Refine intrinsics in stereoCalibrate too");
    cmd->add_option("--threads", args->options.threads, "Corner detection threads (0 = all cores)");
    cmd->callback([args] {
      args->options.board = calib::ParseBoardSpec(args->board, args->square);
      const auto pairs = args->input.Pairs();
      spdlog::info("calibrating from {} pairs, board {} with {} squares", pairs.size(), args->board, args->square);
      const auto report = calib::CalibrateStereo(pairs, args->options);
      std::fputs(report.FormatText().c_str(), stdout);
      SaveStereoCalibration(args->output, report.calibration);
      if (!args->report_json.empty()) WriteFileAtomically(args->report_json, report.ToJson() + "\n");
      std::printf("calibration written to %s\n", args->output.c_str());
    });
  }
  // rectify
  {
    struct Args {
      InputArgs input;
      std::string calib;
      std::string output = "rectified";
      bool preview = true;
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("rectify", "Undistort + rectify stereo pairs with a calibration");
    AddInputOptions(cmd, args->input);
    cmd->add_option("--calib", args->calib, "Calibration YAML from `vitrine calibrate`")->required();
    cmd->add_option("-o,--output", args->output, "Output folder (left/, right/, preview/)")->capture_default_str();
    cmd->add_flag("!--no-preview", args->preview, "Do not write side-by-side previews with epipolar lines");
    cmd->callback([args] {
      const calib::Rectifier rectifier(LoadStereoCalibration(args->calib));
      const auto pairs = args->input.Pairs();
      const fs::path out(args->output);
      Progress progress("rectifying", pairs.size());
      for (std::size_t i = 0; i < pairs.size(); ++i) {
        const auto frame = pairs[i].load();
        const auto rect = rectifier.Rectify(frame.left, frame.right, pairs[i].name);
        const std::string name = fmt::format("{:04d}.png", i);
        WriteImage(out / "left" / name, rect.left);
        WriteImage(out / "right" / name, rect.right);
        if (args->preview) WriteImage(out / "preview" / name, calib::MakeEpipolarPreview(rect));
        progress.Advance();
      }
      progress.Finish();
      std::printf("%zu rectified pairs written to %s/{left,right%s}\n", pairs.size(), args->output.c_str(),
                  args->preview ? ",preview" : "");
    });
  }
  // split
  {
    struct Args {
      std::vector<std::string> frames;
      CompositeArgs composite;
      std::string output = "split";
    };
    auto args = std::make_shared<Args>();
    CLI::App* cmd = app.add_subcommand("split", "Split composite (side-by-side / top-bottom) frames into left/right images");
    cmd->add_option("frames", args->frames, "Composite frames (files or quoted globs)")->required();
    AddCompositeOptions(cmd, args->composite);
    cmd->add_flag("--swap", args->composite.swap, "The first half is the RIGHT view");
    cmd->add_option("-o,--output", args->output, "Output folder (left/, right/)")->capture_default_str();
    cmd->callback([args] {
      const auto files = ExpandFileList(args->frames);
      const auto options = args->composite.ToOptions();
      Progress progress("splitting", files.size());
      for (const auto& f : files) {
        const auto frame = calib::SplitComposite(ReadImage(f, -1), options, f.string());
        const std::string name = f.stem().string() + ".png";
        WriteImage(fs::path(args->output) / "left" / name, frame.left);
        WriteImage(fs::path(args->output) / "right" / name, frame.right);
        progress.Advance();
      }
      progress.Finish();
      std::printf("%zu frames split into %s/left and %s/right\n", files.size(), args->output.c_str(), args->output.c_str());
    });
  }
}

}  // namespace vitrine::app
