#pragma once
// The structure of a questionnaire: items, their groups (sub-scales), the answer scale and
// which response columns hold demographics. Read from a small YAML file (groups.yaml).
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace vitrine::survey {

// Closed answer scale [min, max] of integer scores (e.g. 1-5 MOS).
struct Scale {
  int min = 1;
  int max = 5;
  int Points() const { return max - min + 1; }
  bool Contains(int v) const { return v >= min && v <= max; }
  bool operator==(const Scale&) const = default;
};

// Parses "1-5", "0-10", "1..7" or "1:5"; throws OptionsError on anything else or on
// a scale with fewer than 2 or more than 101 points.
Scale ParseScale(const std::string& text);

struct Item {
  std::string column;     // response column holding the answers (e.g. "Q1")
  std::string text;       // the question as asked (may be empty)
  bool reversed = false;  // negatively worded: recoded to min+max-v for reliability and MOS
  bool operator==(const Item&) const = default;
};

struct ItemGroup {
  std::string name;
  std::vector<Item> items;
  bool operator==(const ItemGroup&) const = default;
};

// Names of the optional demographic columns; empty = not present.
struct DemographicColumns {
  std::string id;     // respondent identifier, used in messages
  std::string age;    // years
  std::string sex;    // m/f/male/female/... (others counted as "other")
  std::string stage;  // study stage or participant group (e.g. pilot/main)
  bool operator==(const DemographicColumns&) const = default;
};

struct Questionnaire {
  std::string title;
  Scale scale;
  std::map<int, std::string> score_labels;  // e.g. 1 -> "Bad"; shown in legends
  std::vector<ItemGroup> groups;
  DemographicColumns demographics;
  // True when `demographics` came from the file; otherwise the defaults (age, sex/gender,
  // stage) are only used when such columns exist.
  bool demographics_explicit = false;

  // All items in group order.
  std::vector<const Item*> AllItems() const;
  // Label of score v: the configured one, else the ITU-T P.800 ACR words for a 1-5 scale, else "".
  std::string ScoreLabel(int v) const;
  // Throws InputError(source, ...) on duplicate items, empty groups, labels outside the scale, etc.
  void Validate(const std::string& source) const;
  bool operator==(const Questionnaire&) const = default;
};

// Reads a questionnaire from YAML text / file. Format (see data/survey/groups.yaml):
//   title: Virtual museum visit
//   scale: 1-5                      # or [1, 5]
//   score_labels: {1: Bad, 2: Poor, 3: Fair, 4: Good, 5: Excellent}
//   demographics: {id: respondent, age: age, sex: sex, stage: stage}
//   groups:
//     - name: Content presentation
//       items:
//         - Q1: The exhibits are presented clearly      # column: question text
//         - Q2                                           # column only
//   reverse: [Q7]                   # negatively worded items
// Errors are InputError naming `source` and the line.
Questionnaire ParseQuestionnaireYaml(const std::string& yaml_text, const std::string& source);
Questionnaire ReadQuestionnaire(const std::filesystem::path& path);

// Writes the questionnaire back as YAML in the format above.
std::string QuestionnaireToYaml(const Questionnaire& q);

// The demo questionnaire (seed A's 11-item MOS study): content presentation (Q1-Q4),
// function design (Q5-Q8), usage feeling (Q9-Q11); identical to data/survey/groups.yaml.
Questionnaire SampleQuestionnaire();

}  // namespace vitrine::survey
