#include "vitrine/survey/analysis.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/survey/report.h"

namespace vitrine::survey {
namespace {

using ::testing::HasSubstr;

// Two groups: G1 = the hand-worked example of reliability_test.cc (alpha 0.84), G2 = the
// two-item example of reliability_test.cc plus a fifth respondent (3, 3):
//   y1 = 1 2 3 4 3, y2 = 2 1 4 3 3, both mean 2.6; deviations y1 -1.6 -0.6 0.4 1.4 0.4,
//   y2 -0.6 -1.6 1.4 0.4 0.4 -> variances 5.2/4 = 1.3, covariance (0.96+0.96+0.56+0.56+0.16)/4 = 0.8;
//   alpha = 2 (1 - 2.6 / (2.6 + 1.6)) = 16/21 = 0.761905 (good).
const char* kCsv =
    "id,stage,age,sex,x1,x2,x3,y1,y2\n"
    "R1,pilot,20,M,1,2,1,1,2\n"
    "R2,pilot,30,F,2,2,3,2,1\n"
    "R3,main,40,f,3,4,3,3,4\n"
    "R4,main,50,male,4,4,5,4,3\n"
    "R5,main,,x,5,3,3,3,3\n";

Questionnaire TwoGroups() {
  return ParseQuestionnaireYaml(R"(
title: Unit study
groups:
  - name: G1
    items: [x1, {x2: Second question}, x3]
  - name: G2
    items: [y1, y2]
)",
                                "groups.yaml");
}

std::string ErrorOf(const std::string& csv, const AnalysisOptions& o = {}, Questionnaire q = TwoGroups()) {
  try {
    AnalyzeSurvey(ParseCsv(csv, "answers.csv"), q, o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Analysis, HandWorkedGroupsItemsAndParticipants) {
  const SurveyReport rep = AnalyzeSurvey(ParseCsv(kCsv, "answers.csv"), TwoGroups());
  EXPECT_EQ(rep.respondents_read, 5);
  EXPECT_EQ(rep.respondents_analysed, 5);
  EXPECT_THAT(rep.missing_statement, HasSubstr("No missing answers"));
  ASSERT_EQ(rep.groups.size(), 2u);
  EXPECT_NEAR(rep.groups[0].reliability.alpha, 0.84, 1e-12);
  EXPECT_NEAR(rep.groups[0].reliability.standardized_alpha, 0.859044, 1e-6);
  EXPECT_EQ(rep.groups[0].reliability.verdict, Verdict::kHigh);
  EXPECT_NEAR(rep.groups[1].reliability.alpha, 16.0 / 21.0, 1e-12);
  EXPECT_EQ(rep.groups[1].reliability.verdict, Verdict::kGood);
  // Group MOS: respondents' means over x1..x3 are 4/3, 7/3, 10/3, 13/3, 11/3 -> 3.
  EXPECT_NEAR(rep.groups[0].mos, 3.0, 1e-12);
  // Overall alpha (5 items) equals the variance-of-sums computation on all columns.
  const ScoreRows all = {{1, 2, 1, 1, 2}, {2, 2, 3, 2, 1}, {3, 4, 3, 3, 4}, {4, 4, 5, 4, 3}, {5, 3, 3, 3, 3}};
  EXPECT_NEAR(rep.overall.reliability.alpha, CronbachAlphaFromSums(all), 1e-12);

  ASSERT_EQ(rep.items.size(), 5u);
  const ItemStats& x1 = rep.items[0];
  EXPECT_EQ(x1.group, "G1");
  EXPECT_EQ(x1.n, 5);
  EXPECT_DOUBLE_EQ(x1.mean, 3.0);
  EXPECT_NEAR(x1.sd, std::sqrt(2.5), 1e-12);
  // t(0.975, 4) = 2.7764: half width 2.7764 * 1.5811 / sqrt(5) = 1.9632.
  EXPECT_NEAR(x1.ci_low, 3.0 - 1.9632, 1e-3);
  EXPECT_NEAR(x1.ci_high, 3.0 + 1.9632, 1e-3);
  EXPECT_EQ(x1.counts, (std::vector<int>{1, 1, 1, 1, 1}));
  EXPECT_EQ(rep.items[1].counts, (std::vector<int>{0, 2, 1, 2, 0}));
  EXPECT_EQ(rep.items[1].text, "Second question");
  EXPECT_NEAR(x1.citc, 0.707107, 1e-6);
  EXPECT_NEAR(rep.items[2].alpha_if_deleted, 0.727273, 1e-6);
  EXPECT_TRUE(std::isnan(rep.items[3].alpha_if_deleted));  // 2-item group

  // Participants: pilot (R1, R2), main (R3..R5), all.
  ASSERT_EQ(rep.participants.size(), 3u);
  const ParticipantStats& pilot = rep.participants[0];
  EXPECT_EQ(pilot.stage, "pilot");
  EXPECT_EQ(pilot.n, 2);
  EXPECT_DOUBLE_EQ(pilot.age_mean, 25.0);
  EXPECT_NEAR(pilot.age_sd, std::sqrt(50.0), 1e-12);
  EXPECT_EQ(pilot.male, 1);
  EXPECT_EQ(pilot.female, 1);
  const ParticipantStats& main = rep.participants[1];
  EXPECT_EQ(main.age_n, 2);  // R5 gave no age
  EXPECT_DOUBLE_EQ(main.age_mean, 45.0);
  EXPECT_EQ(main.male, 1);
  EXPECT_EQ(main.female, 1);
  EXPECT_EQ(main.other, 1);  // "x"
  const ParticipantStats& all_p = rep.participants[2];
  EXPECT_EQ(all_p.stage, "all");
  EXPECT_EQ(all_p.n, 5);
  EXPECT_DOUBLE_EQ(all_p.age_mean, 35.0);
  EXPECT_DOUBLE_EQ(all_p.MaleToFemale(), 1.0);
}

TEST(Analysis, ListwiseDeletionIsDefaultAndStated) {
  // R6 skipped x3 ("NA") and R7 skipped y1 (empty): both are removed; the numbers are those of R1..R5.
  const std::string csv = std::string(kCsv) + "R6,main,33,F,1,5,NA,5,5\nR7,main,28,M,5,1,1,,1\n";
  const SurveyReport rep = AnalyzeSurvey(ParseCsv(csv, "answers.csv"), TwoGroups());
  EXPECT_EQ(rep.missing, MissingPolicy::kListwise);
  EXPECT_EQ(rep.respondents_read, 7);
  EXPECT_EQ(rep.respondents_complete, 5);
  EXPECT_EQ(rep.respondents_analysed, 5);
  EXPECT_THAT(rep.missing_statement, HasSubstr("Listwise deletion: 2 of 7 respondents"));
  EXPECT_NEAR(rep.groups[0].reliability.alpha, 0.84, 1e-12);
  EXPECT_EQ(rep.items[0].n, 5);
  EXPECT_EQ(rep.items[2].missing, 1);
  EXPECT_EQ(rep.participants.back().n, 7);         // participants: everyone who took part
  EXPECT_EQ(rep.participants.back().analysed, 5);  // of them in the analysis
  EXPECT_FALSE(rep.warnings.empty());              // 2/7 removed > 20%
  EXPECT_THAT(FormatReportTable(rep), HasSubstr("Listwise deletion"));
}

TEST(Analysis, PairwiseAndGroupwiseUseAvailableAnswers) {
  const std::string csv = std::string(kCsv) + "R6,main,33,F,1,5,NA,5,5\n";
  AnalysisOptions o;
  o.missing = MissingPolicy::kGroupwise;
  const SurveyReport g = AnalyzeSurvey(ParseCsv(csv, "answers.csv"), TwoGroups(), o);
  EXPECT_EQ(g.groups[0].n, 5);  // G1: R6 lacks x3
  EXPECT_EQ(g.groups[1].n, 6);  // G2: R6 counts
  EXPECT_NEAR(g.groups[0].reliability.alpha, 0.84, 1e-12);
  EXPECT_EQ(g.items[0].n, 6);  // item statistics from all answers
  EXPECT_THAT(g.missing_statement, HasSubstr("Groupwise"));

  o.missing = MissingPolicy::kPairwise;
  const SurveyReport p = AnalyzeSurvey(ParseCsv(csv, "answers.csv"), TwoGroups(), o);
  EXPECT_EQ(p.groups[0].n, 5);  // smallest pairwise n (pairs with x3)
  // Independent: pairwise covariance of G1 computed by PairwiseCovariance, alpha from it.
  const ScoreRows g1 = {{1, 2, 1}, {2, 2, 3}, {3, 4, 3}, {4, 4, 5}, {5, 3, 3}, {1, 5, std::nan("")}};
  EXPECT_NEAR(p.groups[0].reliability.alpha, CronbachAlpha(PairwiseCovariance(g1)), 1e-12);
  EXPECT_NE(p.groups[0].reliability.alpha, 0.84);
  EXPECT_THAT(p.missing_statement, HasSubstr("Pairwise"));
}

TEST(Analysis, ValuesOutsideTheScaleNameRowAndColumn) {
  const std::string bad = "id,x1,x2,x3,y1,y2\nR1,1,2,1,1,2\nR2,2,6,3,2,1\n";
  EXPECT_THAT(ErrorOf(bad),
              HasSubstr("answers.csv: row 2 (line 3) (respondent R2), column x2: 6 is outside the scale 1-5"));
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,0,1,2\n"), HasSubstr("row 1 (line 2), column x3: 0 is outside"));
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,3.5,1,2\n"), HasSubstr("column x3: '3.5' is not a whole score"));
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,good,1,2\n"), HasSubstr("column x3: 'good' is not a score"));
  // A wider scale accepts 6 (and "4.0" is a whole score).
  AnalysisOptions o;
  o.scale = Scale{1, 7};
  const SurveyReport rep =
      AnalyzeSurvey(ParseCsv("x1,x2,x3,y1,y2\n1,6,1,1,2\n2,4.0,3,2,1\n7,3,2,3,3\n", "a.csv"), TwoGroups(), o);
  EXPECT_EQ(rep.items[1].counts.size(), 7u);
  EXPECT_EQ(rep.items[1].counts[5], 1);
  EXPECT_EQ(rep.score_labels[0], "");  // no ACR words for 1-7
}

TEST(Analysis, TooFewRespondentsIsAClearError) {
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,3,1,2\n"), HasSubstr("only 1 respondent"));
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n"), HasSubstr("no responses"));
  // Listwise leaves 1 complete respondent.
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,3,1,2\n2,,3,1,2\n3,2,,1,2\n"),
              HasSubstr("only 1 of 3 respondents answered every item"));
  // Groupwise: G2 has only one complete respondent.
  AnalysisOptions o;
  o.missing = MissingPolicy::kGroupwise;
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,3,1,2\n2,2,3,,2\n3,2,1,1,\n", o),
              HasSubstr("group 'G2': only 1 respondent(s) answered all of its items"));
}

TEST(Analysis, AllMissingColumnAndMissingColumns) {
  EXPECT_THAT(ErrorOf("x1,x2,x3,y1,y2\n1,2,3,,2\n2,2,3,NA,2\n"),
              HasSubstr("column y1 (group 'G2') has no answers: all 2 respondents left it empty"));
  EXPECT_THAT(ErrorOf("x1,x2,y1,y2\n1,2,1,2\n"), HasSubstr("item column 'x3' (group 'G1') is not in the responses"));
  Questionnaire q = TwoGroups();
  q.demographics = {"", "years", "", ""};
  q.demographics_explicit = true;
  EXPECT_THAT(ErrorOf(kCsv, {}, q), HasSubstr("age column 'years' (named in the questionnaire) is not in the responses"));
  EXPECT_THAT(ErrorOf("age,x1,x2,x3,y1,y2\nold,1,2,3,1,2\n30,2,2,3,1,1\n"),
              HasSubstr("row 1 (line 2), column age: 'old' is not an age in years"));
}

TEST(Analysis, ReversedItemsAreRecodedForReliability) {
  // x2 stored reversed (6 - x2): marked 'reverse', the reliability equals the hand example's.
  Questionnaire q = TwoGroups();
  q.groups[0].items[1].reversed = true;
  const SurveyReport rep = AnalyzeSurvey(
      ParseCsv("x1,x2,x3,y1,y2\n1,4,1,1,2\n2,4,3,2,1\n3,2,3,3,4\n4,2,5,4,3\n5,3,3,3,3\n", "r.csv"), q);
  EXPECT_NEAR(rep.groups[0].reliability.alpha, 0.84, 1e-12);
  EXPECT_EQ(rep.items[1].counts, (std::vector<int>{0, 2, 1, 2, 0}));  // as answered: 4 4 2 2 3
  EXPECT_TRUE(rep.items[1].reversed);
  // Not marked: alpha drops and the item-total correlation is negative.
  const SurveyReport plain = AnalyzeSurvey(
      ParseCsv("x1,x2,x3,y1,y2\n1,4,1,1,2\n2,4,3,2,1\n3,2,3,3,4\n4,2,5,4,3\n5,3,3,3,3\n", "r.csv"), TwoGroups());
  EXPECT_LT(plain.groups[0].reliability.alpha, 0.5);
  EXPECT_LT(plain.items[1].citc, 0);
}

TEST(Analysis, ReportTableCsvAndJson) {
  const SurveyReport rep = AnalyzeSurvey(ParseCsv(kCsv, "answers.csv"), TwoGroups());
  const std::string table = FormatReportTable(rep);
  EXPECT_THAT(table, HasSubstr("Unit study"));
  EXPECT_THAT(table, HasSubstr("0.840"));
  EXPECT_THAT(table, HasSubstr("high"));
  EXPECT_THAT(table, HasSubstr("pilot"));
  EXPECT_THAT(table, HasSubstr("Second question"));
  const nlohmann::json j = nlohmann::json::parse(ReportJson(rep));
  EXPECT_NEAR(j["groups"][0]["alpha"].get<double>(), 0.84, 1e-12);
  EXPECT_EQ(j["groups"][0]["verdict"], "high");
  EXPECT_EQ(j["items"][0]["counts"]["3"], 1);
  EXPECT_TRUE(j["items"][3]["alpha_if_deleted"].is_null());
  EXPECT_EQ(j["missing"]["policy"], "listwise");
  EXPECT_EQ(j["participants"][2]["stage"], "all");
  const RawResponses items = ParseCsv(ItemsCsv(rep), "items.csv");
  ASSERT_EQ(items.rows.size(), 5u);
  EXPECT_EQ(items.rows[0].cells[items.ColumnIndex("mos")], "3.0000");
  EXPECT_EQ(items.rows[3].cells[items.ColumnIndex("alpha_if_deleted")], "");
  const RawResponses groups = ParseCsv(GroupsCsv(rep), "groups.csv");
  ASSERT_EQ(groups.rows.size(), 3u);
  EXPECT_EQ(groups.rows[2].cells[0], "Overall");
  EXPECT_EQ(groups.rows[0].cells[groups.ColumnIndex("alpha")], "0.8400");
  EXPECT_EQ(ParseCsv(ParticipantsCsv(rep), "p.csv").rows.size(), 3u);
}

TEST(Analysis, OptionParsing) {
  EXPECT_EQ(ParseMissingPolicy("Listwise"), MissingPolicy::kListwise);
  EXPECT_EQ(ParseMissingPolicy("group"), MissingPolicy::kGroupwise);
  EXPECT_EQ(ParseMissingPolicy("pairwise"), MissingPolicy::kPairwise);
  EXPECT_THROW(ParseMissingPolicy("mean"), OptionsError);
  AnalysisOptions o;
  o.scale = Scale{3, 3};
  EXPECT_THROW(o.Check(), OptionsError);
}

}  // namespace
}  // namespace vitrine::survey

namespace vitrine::survey {
namespace {

TEST(Analysis, GuessedDemographicsNeverTakeItems) {
  // "group" would be guessed as the stage column, but here it is an item.
  const Questionnaire q = ParseQuestionnaireYaml("groups:\n  - name: G\n    items: [group, b]\n", "g.yaml");
  const SurveyReport rep = AnalyzeSurvey(ParseCsv("Age,group,b\n20,1,2\n30,2,3\n40,3,3\n", "a.csv"), q);
  EXPECT_FALSE(rep.has_stage);
  EXPECT_TRUE(rep.has_age);  // matched case-insensitively
  EXPECT_DOUBLE_EQ(rep.participants.back().age_mean, 30.0);
}

}  // namespace
}  // namespace vitrine::survey
