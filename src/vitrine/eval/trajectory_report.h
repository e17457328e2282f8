#pragma once
// What `vitrine eval traj` shows: a table, a JSON report and a top-view plot of a trajectory evaluation.
#include <opencv2/core.hpp>
#include <string>

#include "vitrine/eval/trajectory_metrics.h"

namespace vitrine::eval {

// Readable table: inputs, pairs, alignment, ATE and RPE statistics.
std::string FormatTrajectoryEvalTable(const TrajectoryEvalResult& r);

// JSON report (pretty-printed): inputs, options, pair counts, alignment, ATE and RPE statistics
// (evo's names: rmse, mean, median, std, min, max, sse).
std::string TrajectoryEvalJson(const TrajectoryEvalResult& r);

struct TrajectoryPlotOptions {
  int width = 1000, height = 800;  // pixels
};

// The plane of the two axes along which the ground truth spreads most (x-y for a ground vehicle
// or a walk): ground truth in grey, the aligned estimate coloured by its ATE, colour bar, scale bar
// and legend. BGR 8-bit.
cv::Mat RenderTrajectoryPlot(const TrajectoryEvalResult& r, const TrajectoryPlotOptions& options = {});

}  // namespace vitrine::eval
