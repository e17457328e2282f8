#pragma once
// Plausible synthetic questionnaire answers for demos and tests: a latent-factor model
// (one general satisfaction factor, one factor per group, item noise) rounded to the scale,
// so items within a group correlate more than items across groups. Deterministic for a seed
// on every platform (own generator and normal deviates, no std:: distributions).
#include <cstdint>
#include <string>

#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/response_source.h"

namespace vitrine::survey {

struct SimulationOptions {
  int respondents = 60;
  std::uint64_t seed = 1;
  int stages = 2;              // respondents split evenly into "stage 1" .. "stage N"
  double missing_rate = 0.01;  // probability that an answer is left empty
  double general_loading = 0.7;  // correlation between group factors (through the general factor)
  double item_noise = 0.55;      // item-specific noise relative to the group factor (smaller = higher alpha)
  void Check() const;
};

// Columns: <id column> (or "respondent"), stage, age, sex, then the items in questionnaire order.
RawResponses SimulateResponses(const Questionnaire& questionnaire, const SimulationOptions& options = {});

// The simulated table as CSV text.
std::string SimulateResponsesCsv(const Questionnaire& questionnaire, const SimulationOptions& options = {});

}  // namespace vitrine::survey
