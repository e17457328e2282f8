#include "vitrine/survey/charts.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "vitrine/survey/analysis.h"
#include "vitrine/survey/simulate.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::survey {
namespace {

using ::testing::HasSubstr;

DistributionChart Example(bool percent = false) {
  DistributionChart c;
  c.title = "Content presentation: score distribution per item (n = 10)";
  c.items = {"Q1", "Q2"};
  c.questions = {"Clear <exhibits> & text", ""};
  c.mos = {3.0, 4.2};
  c.legend = {"1 Bad", "2 Poor", "3 Fair", "4 Good", "5 Excellent"};
  c.counts = {{1, 2, 4, 2, 1}, {0, 0, 2, 4, 4}};
  c.percent = percent;
  return c;
}

// Heights of the bars (rects with a <title> child) in document order.
std::vector<double> BarHeights(const std::string& svg) {
  static const std::regex bar(R"re(<rect x="[-\d.]+" y="[-\d.]+" width="[\d.]+" height="([\d.]+)" fill="rgb\([^)]*\)" stroke="#555" stroke-width="0.6"><title>)re");
  std::vector<double> h;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), bar); it != std::sregex_iterator(); ++it) {
    h.push_back(std::stod((*it)[1]));
  }
  return h;
}

TEST(Charts, SvgHasAxesLegendAndProportionalBars) {
  const std::string svg = RenderChartSvg(Example());
  EXPECT_THAT(svg, HasSubstr("<svg xmlns=\"http://www.w3.org/2000/svg\""));
  EXPECT_THAT(svg, HasSubstr("Content presentation: score distribution per item (n = 10)"));
  EXPECT_THAT(svg, HasSubstr(">Respondents</text>"));
  EXPECT_THAT(svg, HasSubstr(">5 Excellent</text>"));
  EXPECT_THAT(svg, HasSubstr(">MOS 4.20</text>"));
  EXPECT_THAT(svg, HasSubstr("Clear &lt;exhibits&gt; &amp; text"));  // escaped
  EXPECT_EQ(svg.find("<exhibits>"), std::string::npos);
  EXPECT_THAT(svg, HasSubstr("</svg>"));
  const std::vector<double> h = BarHeights(svg);
  ASSERT_EQ(h.size(), 10u);  // 2 items x 5 scores
  // Heights proportional to the counts (rounding to whole pixels: +-1).
  const double unit = h[2] / 4.0;
  ASSERT_GT(unit, 10.0);
  const int counts[] = {1, 2, 4, 2, 1, 0, 0, 2, 4, 4};
  for (int i = 0; i < 10; ++i) EXPECT_NEAR(h[i], counts[i] * unit, 1.0) << i;
}

TEST(Charts, PercentMode) {
  const std::string svg = RenderChartSvg(Example(true));
  EXPECT_THAT(svg, HasSubstr("Share of answers (%)"));
  const std::vector<double> h = BarHeights(svg);
  ASSERT_EQ(h.size(), 10u);
  // Q1: 4 of 10 = 40%, Q2: 4 of 10 = 40% -> equal bars.
  EXPECT_NEAR(h[2], h[8], 1.0);
}

TEST(Charts, PngIsDrawnWithScoreColours) {
  const cv::Mat img = RenderChartPng(Example());
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.type(), CV_8UC3);
  EXPECT_GE(img.cols, 640);
  // The darkest red (score 1) and green (score 5) bars are present: count their pixels.
  auto count = [&](cv::Vec3b bgr) {
    int n = 0;
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) n += img.at<cv::Vec3b>(y, x) == bgr;
    return n;
  };
  const int red = count({28, 25, 215}), green = count({65, 150, 26});
  EXPECT_GT(red, 100);
  // Green: Q1 one respondent, Q2 four, plus the legend box -> clearly more than red's 1 + 0 + legend.
  EXPECT_GT(green, 2 * red);
  // Mostly white background, some black text.
  EXPECT_GT(count({255, 255, 255}), img.total() / 2);
  EXPECT_GT(count({0, 0, 0}), 200);
}

TEST(Charts, WritesOneChartPerGroupPlusOverall) {
  SimulationOptions so;
  so.respondents = 30;
  const Questionnaire q = SampleQuestionnaire();
  const SurveyReport rep = AnalyzeSurvey(SimulateResponses(q, so), q);
  vitrine::testing::TempDir dir;
  const auto files = WriteDistributionCharts(rep, dir.path());
  ASSERT_EQ(files.size(), 8u);  // 3 groups + overall, svg + png each
  EXPECT_EQ(files[0].filename(), "distribution_content_presentation.svg");
  EXPECT_EQ(files[1].filename(), "distribution_content_presentation.png");
  EXPECT_EQ(files[6].filename(), "distribution_overall.svg");
  const cv::Mat png = cv::imread(files[1].string());
  EXPECT_FALSE(png.empty());
  EXPECT_EQ(BarHeights(RenderChartSvg(MakeDistributionCharts(rep)[2])).size(), 15u);  // usage feeling: 3 x 5
}

TEST(Charts, Slug) {
  EXPECT_EQ(Slug("Content presentation"), "content_presentation");
  EXPECT_EQ(Slug("  Function-design (v2) "), "function_design_v2");
  EXPECT_EQ(Slug("\xE5\x86\x85\xE5\xAE\xB9"), "group");
}

}  // namespace
}  // namespace vitrine::survey
