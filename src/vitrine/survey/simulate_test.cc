#include "vitrine/survey/simulate.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/survey/analysis.h"

namespace vitrine::survey {
namespace {

TEST(Simulate, DeterministicAndShaped) {
  const Questionnaire q = SampleQuestionnaire();
  SimulationOptions o;
  o.respondents = 50;
  EXPECT_EQ(SimulateResponsesCsv(q, o), SimulateResponsesCsv(q, o));
  SimulationOptions other = o;
  other.seed = 2;
  EXPECT_NE(SimulateResponsesCsv(q, o), SimulateResponsesCsv(q, other));
  const RawResponses raw = SimulateResponses(q, o);
  ASSERT_EQ(raw.rows.size(), 50u);
  EXPECT_EQ(raw.columns.size(), 4u + 11u);
  EXPECT_EQ(raw.columns[0], "respondent");
  EXPECT_EQ(raw.rows[0].cells[1], "stage 1");
  EXPECT_EQ(raw.rows[49].cells[1], "stage 2");
}

// The generator's factor model makes items correlate more within a group than across groups,
// and every group reliable; more noise lowers alpha.
TEST(Simulate, GroupsAreInternallyConsistent) {
  const Questionnaire q = SampleQuestionnaire();
  SimulationOptions o;
  o.respondents = 400;
  o.missing_rate = 0;
  const SurveyReport rep = AnalyzeSurvey(SimulateResponses(q, o), q);
  for (const auto& g : rep.groups) {
    EXPECT_GT(g.reliability.alpha, 0.7) << g.name;
    EXPECT_LT(g.reliability.alpha, 0.95) << g.name;
    EXPECT_GT(g.mos, 3.2) << g.name;
    EXPECT_LT(g.mos, 4.4) << g.name;
  }
  // Mean correlation within groups exceeds the mean across groups (from the overall covariance).
  const double within = rep.groups[0].reliability.mean_inter_item_correlation;
  const double overall = rep.overall.reliability.mean_inter_item_correlation;
  EXPECT_GT(within, overall + 0.05);
  o.item_noise = 2.0;
  const SurveyReport noisy = AnalyzeSurvey(SimulateResponses(q, o), q);
  EXPECT_LT(noisy.groups[0].reliability.alpha, rep.groups[0].reliability.alpha - 0.1);
}

TEST(Simulate, MissingRateAndReversedItems) {
  Questionnaire q = SampleQuestionnaire();
  q.groups[1].items[3].reversed = true;  // Q8 stored reversed
  SimulationOptions o;
  o.respondents = 300;
  o.missing_rate = 0.05;
  const RawResponses raw = SimulateResponses(q, o);
  int empty = 0;
  for (const auto& r : raw.rows)
    for (std::size_t c = 4; c < r.cells.size(); ++c) empty += r.cells[c].empty();
  EXPECT_NEAR(empty / (300.0 * 11), 0.05, 0.015);
  AnalysisOptions a;
  a.missing = MissingPolicy::kPairwise;
  const SurveyReport marked = AnalyzeSurvey(raw, q, a);
  EXPECT_GT(marked.items[7].citc, 0.3);  // recoded: fits its group
  const SurveyReport unmarked = AnalyzeSurvey(raw, SampleQuestionnaire(), a);
  EXPECT_LT(unmarked.items[7].citc, 0);  // not recoded: correlates negatively
}

TEST(Simulate, OptionsChecked) {
  SimulationOptions o;
  o.respondents = 0;
  o.missing_rate = 1.5;
  EXPECT_THROW(o.Check(), OptionsError);
}

// data/survey/responses.csv is `vitrine survey simulate -o data/survey/responses.csv --respondents 60 --seed 1`.
TEST(Simulate, SampleDataMatchesGenerator) {
  const auto file = std::filesystem::path(VITRINE_SOURCE_DIR) / "data/survey/responses.csv";
  SimulationOptions o;
  o.respondents = 60;
  o.seed = 1;
  EXPECT_EQ(ReadFile(file), SimulateResponsesCsv(SampleQuestionnaire(), o));
}

}  // namespace
}  // namespace vitrine::survey
