// Questionnaire structure YAML (survey/questionnaire, groups.yaml).
#include "fuzz_util.h"
#include "vitrine/survey/questionnaire.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::survey::ParseQuestionnaireYaml(text, "fuzz.yaml"); })
