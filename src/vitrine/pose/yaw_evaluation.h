#pragma once
// Yaw estimation accuracy on rendered scenes with known yaw.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/pose/yaw_synthetic.h"

namespace vitrine::pose {

struct YawEvalRow {
  int index = 0;
  std::string object_class;
  double true_yaw_deg = 0, estimated_yaw_deg = 0;
  double error_deg = 0;  // |wrapped difference|; 180 for failures
  double confidence = 0;
  bool ok = false;
};

struct YawEvalSummary {
  std::string group;  // class name or "all"
  int count = 0, failures = 0;
  double mean = 0, median = 0, max = 0, r2 = 0;  // over the successful estimates
  double within_2deg = 0;                        // fraction of all scenes with error <= 2 deg
};

struct YawEvaluation {
  std::vector<YawEvalRow> rows;
  std::vector<YawEvalSummary> summary;  // one per class, then "all"
};

// Renders scenes 0..n-1 and estimates each one's yaw with its camera geometry
// (or without, then the scene's yaw cannot be compared: geometry must be used).
YawEvaluation EvaluateYawSynthetic(int n, const YawSceneOptions& scenes, const YawOptions& options, int threads = 0);

std::vector<YawEvalSummary> SummarizeYaw(const std::vector<YawEvalRow>& rows);
// Markdown table: group | scenes | failures | mean | median | max | R^2 | <= 2 deg.
std::string FormatYawTable(const std::vector<YawEvalSummary>& summary);
// Histogram of the errors (degrees) of successful estimates.
cv::Mat RenderErrorHistogram(const std::vector<YawEvalRow>& rows, double bin_deg = 0.25, double max_deg = 8);
// Scene image with box and true/estimated yaw, beside the estimator's ROI view.
cv::Mat RenderYawExample(const YawScene& scene, const YawResult& result);

}  // namespace vitrine::pose
