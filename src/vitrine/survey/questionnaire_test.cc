#include "vitrine/survey/questionnaire.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "vitrine/core/error.h"

namespace vitrine::survey {
namespace {

using ::testing::HasSubstr;

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseQuestionnaireYaml(yaml, "groups.yaml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Questionnaire, ParsesFullFormat) {
  const Questionnaire q = ParseQuestionnaireYaml(R"(
title: Test study
scale: [0, 10]
score_labels: {0: Worst, 10: Best}
demographics: {id: who, age: years, sex: gender}
groups:
  - name: First
    items:
      - A1: The first question
      - A2
  - name: Second
    items: [B1, B2, B3]
reverse: [B2]
)",
                                                 "groups.yaml");
  EXPECT_EQ(q.title, "Test study");
  EXPECT_EQ(q.scale, (Scale{0, 10}));
  EXPECT_EQ(q.ScoreLabel(0), "Worst");
  EXPECT_EQ(q.ScoreLabel(5), "");
  ASSERT_EQ(q.groups.size(), 2u);
  EXPECT_EQ(q.groups[0].items[0].column, "A1");
  EXPECT_EQ(q.groups[0].items[0].text, "The first question");
  EXPECT_EQ(q.groups[0].items[1].text, "");
  EXPECT_TRUE(q.groups[1].items[1].reversed);
  EXPECT_FALSE(q.groups[1].items[0].reversed);
  EXPECT_EQ(q.demographics.id, "who");
  EXPECT_EQ(q.demographics.age, "years");
  EXPECT_EQ(q.demographics.stage, "");
  EXPECT_TRUE(q.demographics_explicit);
  EXPECT_EQ(q.AllItems().size(), 5u);
}

TEST(Questionnaire, DefaultsAndAcrLabels) {
  const Questionnaire q = ParseQuestionnaireYaml("groups:\n  - name: G\n    items: [a, b]\n", "g.yaml");
  EXPECT_EQ(q.scale, (Scale{1, 5}));
  EXPECT_EQ(q.ScoreLabel(1), "Bad");
  EXPECT_EQ(q.ScoreLabel(5), "Excellent");
  EXPECT_FALSE(q.demographics_explicit);
  EXPECT_EQ(q.demographics.age, "age");
}

TEST(Questionnaire, YamlRoundTripAndSampleFile) {
  const Questionnaire sample = SampleQuestionnaire();
  EXPECT_EQ(ParseQuestionnaireYaml(QuestionnaireToYaml(sample), "rt"), sample);
  Questionnaire with_reverse = sample;
  with_reverse.groups[1].items[2].reversed = true;
  EXPECT_EQ(ParseQuestionnaireYaml(QuestionnaireToYaml(with_reverse), "rt"), with_reverse);
  // The demo file in the repository is the built-in sample (11 items: 4 + 4 + 3).
  const auto file = std::filesystem::path(VITRINE_SOURCE_DIR) / "data/survey/groups.yaml";
  const Questionnaire from_file = ReadQuestionnaire(file);
  EXPECT_EQ(from_file, sample);
  EXPECT_EQ(from_file.AllItems().size(), 11u);
}

TEST(Questionnaire, ErrorsNameFileAndLine) {
  EXPECT_THAT(ErrorOf("groups: [\n"), HasSubstr("groups.yaml: YAML syntax error at line"));
  EXPECT_THAT(ErrorOf("- a\n- b\n"), HasSubstr("expected a YAML mapping"));
  EXPECT_THAT(ErrorOf("title: x\n"), HasSubstr("missing 'groups:'"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n    itmes: [a]\n"),
              HasSubstr("groups.yaml: line 3: unknown key 'itmes' in a group"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n"), HasSubstr("group 'G' has no 'items'"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n    items: []\n"), HasSubstr("group 'G' has no items"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n    items: [a, b]\n  - name: H\n    items: [b]\n"),
              HasSubstr("item 'b' appears more than once"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n    items: [a]\n  - name: G\n    items: [b]\n"),
              HasSubstr("group 'G' is defined twice"));
  EXPECT_THAT(ErrorOf("scale: 5-1\ngroups:\n  - name: G\n    items: [a]\n"), HasSubstr("line 1: scale '5-1'"));
  EXPECT_THAT(ErrorOf("scale: [1, x]\ngroups:\n  - name: G\n    items: [a]\n"),
              HasSubstr("scale maximum must be an integer, got 'x'"));
  EXPECT_THAT(ErrorOf("score_labels: {7: Great}\ngroups:\n  - name: G\n    items: [a]\n"),
              HasSubstr("score label for 7 is outside the scale 1-5"));
  EXPECT_THAT(ErrorOf("groups:\n  - name: G\n    items: [a]\nreverse: [z]\n"),
              HasSubstr("line 4: reversed item 'z' is not in any group"));
  EXPECT_THAT(ErrorOf("demographics: {age: a}\ngroups:\n  - name: G\n    items: [a]\n"),
              HasSubstr("column 'a' is both an item and a demographic column"));
  EXPECT_THAT(ErrorOf("demographics: {height: h}\ngroups:\n  - name: G\n    items: [a]\n"),
              HasSubstr("unknown key 'height' in demographics"));
}

TEST(Questionnaire, ParseScale) {
  EXPECT_EQ(ParseScale("1-5"), (Scale{1, 5}));
  EXPECT_EQ(ParseScale(" 0..10 "), (Scale{0, 10}));
  EXPECT_EQ(ParseScale("1:7"), (Scale{1, 7}));
  EXPECT_EQ(ParseScale("-3-3"), (Scale{-3, 3}));
  EXPECT_THROW(ParseScale("5"), OptionsError);
  EXPECT_THROW(ParseScale("5-5"), OptionsError);
  EXPECT_THROW(ParseScale("1-500"), OptionsError);
  EXPECT_THROW(ParseScale("a-b"), OptionsError);
  // Found by fuzz/questionnaire_fuzz: std::stoi threw std::out_of_range (an internal error) on this.
  EXPECT_THROW(ParseScale("1-888888888888885"), OptionsError);
  EXPECT_THROW(ParseScale("-99999999999-3"), OptionsError);
}

}  // namespace
}  // namespace vitrine::survey
