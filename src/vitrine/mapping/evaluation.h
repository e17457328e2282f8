#pragma once
// k-fold cross-validation of mapping models and the plots that go with it.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/mapping/mapping_model.h"

namespace vitrine::mapping {

struct MappingErrorStats {
  double mean = 0, median = 0, max = 0, rmse = 0;  // Euclidean error, floor units
  double r2 = 0;  // 1 - SS_res / SS_tot over both coordinates
  int count = 0;
};
// Statistics of predictions against the correspondences' floor points. Non-finite
// predictions count as failures: they are excluded from the statistics and counted.
MappingErrorStats ComputeErrorStats(const Correspondences& data, const std::vector<Eigen::Vector2d>& predicted, int* failures = nullptr);

struct CrossValidationOptions {
  int folds = 5;
  unsigned seed = 1;  // shuffles the rows before cutting folds
  // > 0: each fold trains on only this many of its training rows (in shuffled order),
  // e.g. the dozen floor markers a site calibration measures; tests on the whole held-out fold.
  int max_train = 0;
  void Check() const;
};

struct ModelScore {
  std::string model;
  MappingErrorStats stats;  // out-of-fold
  int failures = 0;         // out-of-fold predictions that were not finite
  double fit_seconds = 0;   // total over folds
  std::vector<Eigen::Vector2d> predicted;  // out-of-fold prediction per row
};

// Every model is fitted `folds` times on the other folds and predicts the held-out one.
std::vector<ModelScore> CrossValidate(const Correspondences& data, const std::vector<std::string>& models, const MappingModelOptions& model_options, const CrossValidationOptions& options);

// Markdown table: model | mean | median | max | RMSE | R^2 | fit time.
std::string FormatScoreTable(const std::vector<ModelScore>& scores, const std::string& unit = "m");

// One tile per model: true floor points (grey) and predictions (coloured by error), with
// error segments, axes in floor units. For looking at where each model fails.
cv::Mat RenderScatterPlots(const Correspondences& data, const std::vector<ModelScore>& scores, int tile_size = 420);

}  // namespace vitrine::mapping
