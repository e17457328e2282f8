#pragma once
// Bar charts of the score distribution per item, one chart per group (as seed A's Figs. 7-9):
// for every item a cluster of bars, one per score, coloured red (lowest) to green (highest),
// with axes, ticks, grid, count labels, MOS under each item and a legend of the scores.
// The same layout is rendered as hand-written SVG and as PNG (OpenCV drawing).
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/survey/analysis.h"

namespace vitrine::survey {

struct ChartOptions {
  bool percent = false;  // y axis: share of the item's answers (%) instead of counts
  int height = 460;      // pixels (the width follows from the number of items and scores)
  void Check() const;
};

struct DistributionChart {
  std::string title;
  std::vector<std::string> items;      // x labels (item columns)
  std::vector<std::string> questions;  // item texts (SVG tooltips)
  std::vector<double> mos;             // per item, shown under the label
  std::vector<std::string> legend;     // per score: "1 Bad"
  std::vector<std::vector<int>> counts;  // [item][score]
  bool percent = false;
  int height = 460;
};

// One chart per group of the report, plus one of all items ("Overall").
std::vector<DistributionChart> MakeDistributionCharts(const SurveyReport& report, const ChartOptions& options = {});

std::string RenderChartSvg(const DistributionChart& chart);
cv::Mat RenderChartPng(const DistributionChart& chart);  // BGR, CV_8UC3

// Writes distribution_<group>.svg/.png for each group and distribution_overall.svg/.png;
// returns the paths written.
std::vector<std::filesystem::path> WriteDistributionCharts(const SurveyReport& report,
                                                           const std::filesystem::path& dir,
                                                           const ChartOptions& options = {});

// "Content presentation" -> "content_presentation" (ASCII letters, digits and '_').
std::string Slug(const std::string& name);

}  // namespace vitrine::survey
