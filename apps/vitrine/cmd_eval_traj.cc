// `vitrine eval traj GT EST`: ATE and RPE of an estimated trajectory against ground truth, as evo
// computes them (association, Umeyama alignment, statistics); table, JSON report and plot.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <memory>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/eval/trajectory_metrics.h"
#include "vitrine/eval/trajectory_report.h"

namespace vitrine::app {
namespace {

struct EvalTrajArgs {
  std::string gt, est, times;
  std::string align = "se3";
  double max_dt = 0.02;
  double offset = 0;
  double rpe_delta = 1;
  std::string rpe_unit = "frames";
  bool rpe_all_pairs = false;
  std::string report, plot;
};

void Run(const EvalTrajArgs& a) {
  eval::TrajectoryEvalOptions o;
  o.align = eval::ParseTrajectoryAlignment(a.align);
  o.rpe_unit = eval::ParseRpeUnit(a.rpe_unit);
  o.max_dt = a.max_dt;
  o.offset = a.offset;
  o.rpe_delta = a.rpe_delta;
  o.rpe_all_pairs = a.rpe_all_pairs;
  o.Check();
  if (!a.plot.empty()) {
    std::string ext = fs::path(a.plot).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (ext != ".png" && ext != ".jpg" && ext != ".jpeg") {
      throw OptionsError(fmt::format("--plot: '{}' must end in .png or .jpg", a.plot));
    }
  }
  for (const std::string* out : {&a.report, &a.plot}) {
    if (!out->empty() && (*out == a.gt || *out == a.est || *out == a.times)) {
      throw OptionsError(fmt::format("{}: '{}' is an input", out == &a.report ? "-o" : "--plot", *out));
    }
  }

  const eval::LoadedTrajectory gt = eval::LoadTrajectory(a.gt, a.times);
  const eval::LoadedTrajectory est = eval::LoadTrajectory(a.est, a.times);
  if (!a.times.empty() && gt.format != eval::TrajectoryFormat::kKitti && est.format != eval::TrajectoryFormat::kKitti) {
    throw OptionsError(fmt::format("--times: neither {} nor {} is a KITTI trajectory (they have timestamps)", a.gt, a.est));
  }
  // A KITTI file without --times has line indices for timestamps: it can only be matched by index
  // with another such file of the same length.
  if (gt.index_stamps != est.index_stamps) {
    const std::string& kitti = gt.index_stamps ? a.gt : a.est;
    const std::string& other = gt.index_stamps ? a.est : a.gt;
    throw InputError(kitti, fmt::format("is a KITTI trajectory without timestamps but {} has timestamps: give the "
                                        "sequence's times.txt with --times",
                                        other));
  }
  if (gt.index_stamps && gt.poses.size() != est.poses.size()) {
    throw InputError(a.est, fmt::format("has {} poses but {} has {}: KITTI trajectories without timestamps are matched "
                                        "by line, so they must be equally long (or give --times)",
                                        est.poses.size(), a.gt, gt.poses.size()));
  }
  spdlog::info("eval traj: {} ({} poses, {}) vs {} ({} poses, {})", a.est, est.poses.size(),
               eval::TrajectoryFormatName(est.format), a.gt, gt.poses.size(), eval::TrajectoryFormatName(gt.format));

  const eval::TrajectoryEvalResult r = eval::EvaluateTrajectory(gt.poses, est.poses, o, a.gt, a.est);
  fmt::print("{}", eval::FormatTrajectoryEvalTable(r));
  if (!a.report.empty()) {
    WriteFileAtomically(a.report, eval::TrajectoryEvalJson(r));
    spdlog::info("wrote {}", a.report);
  }
  if (!a.plot.empty()) {
    WriteImage(a.plot, eval::RenderTrajectoryPlot(r));
    spdlog::info("wrote {}", a.plot);
  }
}

}  // namespace

void RegisterEvalTrajCommand(CLI::App& app) {
  CLI::App* eval_cmd = GetOrAddSubcommand(app, "eval", "Evaluate results against ground truth");
  auto a = std::make_shared<EvalTrajArgs>();
  CLI::App* cmd = eval_cmd->add_subcommand(
      "traj",
      "Trajectory accuracy as evo computes it: timestamp association, Umeyama alignment, ATE (APE of the "
      "translation) and RPE (translation, rotation) statistics; table, JSON report and top-view plot");
  cmd->add_option("gt", a->gt, "Ground truth: TUM (t tx ty tz qx qy qz qw), KITTI (3x4 per line) or EuRoC .csv")
      ->required();
  cmd->add_option("est", a->est, "Estimate, in one of the same formats")->required();
  cmd->add_option("--align", a->align, "Alignment of the estimate: se3, sim3 (with scale), origin (first poses "
                                       "made equal) or none")
      ->capture_default_str();
  cmd->add_option("--max-dt", a->max_dt, "Largest timestamp difference of an associated pose pair [s]")
      ->capture_default_str();
  cmd->add_option("--offset", a->offset, "Added to the estimate's timestamps before association [s]")
      ->capture_default_str();
  cmd->add_option("--rpe-delta", a->rpe_delta, "RPE pose distance, in --rpe-unit")->capture_default_str();
  cmd->add_option("--rpe-unit", a->rpe_unit, "RPE delta unit: frames or m (travelled path of the estimate)")
      ->capture_default_str();
  cmd->add_flag("--rpe-all-pairs", a->rpe_all_pairs,
                "RPE over all pose pairs delta apart (default: consecutive pairs, as evo)");
  cmd->add_option("--times", a->times, "Timestamps (one a line, KITTI times.txt) for KITTI-format trajectories");
  cmd->add_option("-o,--output", a->report, "Write the JSON report here");
  cmd->add_option("--plot", a->plot, "Write a top-view plot (PNG) here");
  cmd->callback([a] { Run(*a); });
}

}  // namespace vitrine::app
