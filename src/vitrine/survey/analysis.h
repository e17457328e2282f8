#pragma once
// From raw responses + questionnaire to the full report: per-item descriptive statistics
// and MOS, per-group and overall reliability, participant statistics per stage.
#include <optional>
#include <string>
#include <vector>

#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/reliability.h"
#include "vitrine/survey/response_source.h"

namespace vitrine::survey {

enum class MissingPolicy {
  kListwise,   // drop every respondent with any missing item answer (default)
  kGroupwise,  // per group: drop respondents missing an item of that group
  kPairwise,   // pairwise-complete covariances; item statistics from all answers
};
const char* MissingPolicyName(MissingPolicy p);
// Parses "listwise", "groupwise" (or "group"), "pairwise"; throws OptionsError otherwise.
MissingPolicy ParseMissingPolicy(const std::string& text);

struct AnalysisOptions {
  MissingPolicy missing = MissingPolicy::kListwise;
  std::optional<Scale> scale;  // overrides the questionnaire's scale
  // Cell texts meaning "no answer" (compared after trimming, case-insensitively).
  std::vector<std::string> missing_tokens = {"", "na", "n/a", "nan", "-", ".", "missing"};
  void Check() const;
};

struct ItemStats {
  std::string column, text, group;
  bool reversed = false;
  int n = 0;        // answers used
  int missing = 0;  // respondents (of all read) without an answer
  double mean = 0;  // = MOS of the item (answers as given, also for reversed items)
  double sd = 0;    // sample standard deviation (n-1); NaN when n < 2
  double ci_low = 0, ci_high = 0;  // 95% t-interval of the MOS; NaN when n < 2
  std::vector<int> counts;         // counts[s - scale.min] for each score s
  double citc = 0;                 // corrected item-total correlation within its group
  double alpha_if_deleted = 0;     // group alpha without this item
};

struct GroupStats {
  std::string name;
  std::vector<std::string> items;
  int n = 0;  // respondents behind the reliability numbers
  ReliabilityResult reliability;
  double mos = 0, mos_sd = 0;  // mean (sd) of respondents' group mean scores (reversed items recoded)
};

struct ParticipantStats {
  std::string stage;  // "all" for the total row
  int n = 0;          // respondents read
  int analysed = 0;   // of them, in the reliability sample (listwise) or with any answer
  int age_n = 0;
  double age_mean = 0, age_sd = 0;  // NaN when unknown
  int male = 0, female = 0, other = 0, unknown = 0;
  double MaleToFemale() const;  // NaN without women
};

struct SurveyReport {
  std::string title, source;
  Scale scale;
  std::vector<std::string> score_labels;  // per score from scale.min
  MissingPolicy missing = MissingPolicy::kListwise;
  int respondents_read = 0;
  int respondents_complete = 0;  // answered every item
  int respondents_analysed = 0;  // behind the overall alpha / item statistics
  std::string missing_statement;  // one sentence stating how missing answers were handled
  std::vector<ItemStats> items;   // questionnaire order
  std::vector<GroupStats> groups;
  GroupStats overall;             // all items as one scale
  std::vector<ParticipantStats> participants;  // per stage in order of appearance, then "all"
  bool has_age = false, has_sex = false, has_stage = false;
  std::vector<std::string> warnings;
};

// Throws InputError naming raw.source (and row and column) for: an item column missing from the
// responses, a score outside the scale or not a whole number, an unreadable age, an item nobody
// answered, and fewer than 2 respondents left for the reliability analysis.
SurveyReport AnalyzeSurvey(const RawResponses& raw, const Questionnaire& questionnaire,
                           const AnalysisOptions& options = {});

}  // namespace vitrine::survey
