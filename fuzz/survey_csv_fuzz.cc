// Survey responses CSV (survey/response_source), then the analysis of `vitrine survey` on them
// with a fixed questionnaire (cells to scores, missing answers, reliability).
#include "fuzz_util.h"
#include "vitrine/survey/analysis.h"
#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/response_source.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  static const vitrine::survey::Questionnaire questionnaire = vitrine::survey::ParseQuestionnaireYaml(
      "scale: 1-5\ndemographics: {id: respondent, age: age, sex: sex}\ngroups:\n"
      "  - name: A\n    items: [Q1: a, Q2: b]\n  - name: B\n    items: [Q3: c, Q4: d]\nreverse: [Q4]\n",
      "groups.yaml");
  const vitrine::survey::RawResponses raw = vitrine::survey::ParseCsv(text, "fuzz.csv");
  try {
    vitrine::survey::AnalyzeSurvey(raw, questionnaire);
  } catch (const vitrine::OptionsError&) {
  }
})
