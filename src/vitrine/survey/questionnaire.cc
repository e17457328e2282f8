#include "vitrine/survey/questionnaire.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <charconv>
#include <regex>
#include <set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::survey {

namespace {

[[noreturn]] void Fail(const std::string& source, const YAML::Node& node, const std::string& problem) {
  const YAML::Mark mark = node.Mark();
  if (mark.is_null()) throw InputError(source, problem);
  throw InputError(source, fmt::format("line {}: {}", mark.line + 1, problem));
}

std::string ScalarText(const std::string& source, const YAML::Node& node, const std::string& what) {
  if (!node.IsScalar()) Fail(source, node, fmt::format("{} must be a plain value", what));
  return node.Scalar();
}

int ScalarInt(const std::string& source, const YAML::Node& node, const std::string& what) {
  const std::string text = ScalarText(source, node, what);
  int v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size()) {
    Fail(source, node, fmt::format("{} must be an integer, got '{}'", what, text));
  }
  return v;
}

void CheckKeys(const std::string& source, const YAML::Node& map, const std::set<std::string>& allowed,
               const std::string& where) {
  for (const auto& kv : map) {
    const std::string key = kv.first.Scalar();
    if (!allowed.count(key)) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      Fail(source, kv.first, fmt::format("unknown key '{}' in {} (expected one of: {})", key, where, list));
    }
  }
}

Item ParseItem(const std::string& source, const YAML::Node& node) {
  Item item;
  if (node.IsScalar()) {
    item.column = node.Scalar();
  } else if (node.IsMap() && node.size() == 1) {
    const auto kv = *node.begin();
    item.column = ScalarText(source, kv.first, "item column");
    if (!kv.second.IsNull()) item.text = ScalarText(source, kv.second, "item text");
  } else {
    Fail(source, node, "an item is a column name or 'column: question text'");
  }
  if (item.column.empty()) Fail(source, node, "empty item column name");
  return item;
}

}  // namespace

Scale ParseScale(const std::string& text) {
  static const std::regex pattern(R"(^\s*(-?\d+)\s*(?:-|\.\.|:)\s*(-?\d+)\s*$)");
  std::smatch m;
  if (!std::regex_match(text, m, pattern)) {
    throw OptionsError(fmt::format("scale '{}' is not of the form MIN-MAX (e.g. 1-5)", text));
  }
  // from_chars, not std::stoi: a bound beyond int ("1-888888888888885") is an OptionsError, not std::out_of_range.
  auto bound = [&](const std::ssub_match& part) {
    int v = 0;
    const auto [end, ec] = std::from_chars(part.first.base(), part.second.base(), v);
    if (ec != std::errc() || end != part.second.base()) {
      throw OptionsError(fmt::format("scale '{}': {} is not a small integer", text, part.str()));
    }
    return v;
  };
  Scale s{bound(m[1]), bound(m[2])};
  if (s.max <= s.min) throw OptionsError(fmt::format("scale '{}': maximum must exceed minimum", text));
  if (s.Points() > 101) throw OptionsError(fmt::format("scale '{}': more than 101 points", text));
  return s;
}

std::vector<const Item*> Questionnaire::AllItems() const {
  std::vector<const Item*> all;
  for (const auto& g : groups)
    for (const auto& i : g.items) all.push_back(&i);
  return all;
}

std::string Questionnaire::ScoreLabel(int v) const {
  if (auto it = score_labels.find(v); it != score_labels.end()) return it->second;
  if (scale == Scale{1, 5}) {
    static const char* kAcr[] = {"Bad", "Poor", "Fair", "Good", "Excellent"};
    if (v >= 1 && v <= 5) return kAcr[v - 1];
  }
  return "";
}

void Questionnaire::Validate(const std::string& source) const {
  if (scale.max <= scale.min) throw InputError(source, fmt::format("scale {}-{} is empty", scale.min, scale.max));
  if (groups.empty()) throw InputError(source, "no item groups defined (need 'groups:' with at least one group)");
  std::set<std::string> names, columns;
  for (const auto& g : groups) {
    if (g.name.empty()) throw InputError(source, "a group has no name");
    if (!names.insert(g.name).second) throw InputError(source, fmt::format("group '{}' is defined twice", g.name));
    if (g.items.empty()) throw InputError(source, fmt::format("group '{}' has no items", g.name));
    for (const auto& i : g.items) {
      if (!columns.insert(i.column).second) {
        throw InputError(source, fmt::format("item '{}' appears more than once", i.column));
      }
    }
  }
  for (const auto& [v, label] : score_labels) {
    if (!scale.Contains(v)) {
      throw InputError(source, fmt::format("score label for {} is outside the scale {}-{}", v, scale.min, scale.max));
    }
  }
  const std::string demo[] = {demographics.id, demographics.age, demographics.sex, demographics.stage};
  for (const auto& d : demo) {
    if (!d.empty() && columns.count(d)) {
      throw InputError(source, fmt::format("column '{}' is both an item and a demographic column", d));
    }
  }
}

Questionnaire ParseQuestionnaireYaml(const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw InputError(source, fmt::format("YAML syntax error at line {}, column {}: {}", e.mark.line + 1,
                                         e.mark.column + 1, e.msg));
  }
  if (!root.IsMap()) throw InputError(source, "expected a YAML mapping with 'groups:' at the top level");
  CheckKeys(source, root, {"title", "scale", "score_labels", "demographics", "groups", "reverse"}, "the top level");

  Questionnaire q;
  if (root["title"]) q.title = ScalarText(source, root["title"], "title");
  if (const YAML::Node s = root["scale"]) {
    if (s.IsSequence()) {
      if (s.size() != 2) Fail(source, s, "scale as a list must be [min, max]");
      q.scale = {ScalarInt(source, s[0], "scale minimum"), ScalarInt(source, s[1], "scale maximum")};
      if (q.scale.max <= q.scale.min) Fail(source, s, "scale maximum must exceed the minimum");
    } else {
      try {
        q.scale = ParseScale(ScalarText(source, s, "scale"));
      } catch (const OptionsError& e) {
        Fail(source, s, e.what());
      }
    }
  }
  if (const YAML::Node labels = root["score_labels"]) {
    if (!labels.IsMap()) Fail(source, labels, "score_labels must be a mapping like {1: Bad, 5: Excellent}");
    for (const auto& kv : labels) {
      q.score_labels[ScalarInt(source, kv.first, "score")] = ScalarText(source, kv.second, "score label");
    }
  }
  if (const YAML::Node d = root["demographics"]) {
    if (!d.IsMap()) Fail(source, d, "demographics must be a mapping like {age: age, sex: sex, stage: stage}");
    CheckKeys(source, d, {"id", "age", "sex", "stage"}, "demographics");
    auto get = [&](const char* key) { return d[key] ? ScalarText(source, d[key], key) : std::string(); };
    q.demographics = {get("id"), get("age"), get("sex"), get("stage")};
    q.demographics_explicit = true;
  } else {
    q.demographics = {"", "age", "sex", "stage"};
  }
  const YAML::Node groups = root["groups"];
  if (!groups) throw InputError(source, "missing 'groups:' (the list of item groups)");
  if (!groups.IsSequence()) Fail(source, groups, "'groups' must be a list of {name: ..., items: [...]}");
  for (const auto& gnode : groups) {
    if (!gnode.IsMap()) Fail(source, gnode, "each group must be a mapping with 'name' and 'items'");
    CheckKeys(source, gnode, {"name", "items"}, "a group");
    ItemGroup g;
    if (!gnode["name"]) Fail(source, gnode, "group without 'name'");
    g.name = ScalarText(source, gnode["name"], "group name");
    const YAML::Node items = gnode["items"];
    if (!items) Fail(source, gnode, fmt::format("group '{}' has no 'items'", g.name));
    if (!items.IsSequence()) Fail(source, items, fmt::format("items of group '{}' must be a list", g.name));
    for (const auto& inode : items) g.items.push_back(ParseItem(source, inode));
    q.groups.push_back(std::move(g));
  }
  if (const YAML::Node rev = root["reverse"]) {
    if (!rev.IsSequence()) Fail(source, rev, "'reverse' must be a list of item columns");
    for (const auto& r : rev) {
      const std::string col = ScalarText(source, r, "reversed item");
      bool found = false;
      for (auto& g : q.groups)
        for (auto& i : g.items)
          if (i.column == col) i.reversed = found = true;
      if (!found) Fail(source, r, fmt::format("reversed item '{}' is not in any group", col));
    }
  }
  q.Validate(source);
  return q;
}

Questionnaire ReadQuestionnaire(const std::filesystem::path& path) {
  return ParseQuestionnaireYaml(ReadFile(path), path.string());
}

std::string QuestionnaireToYaml(const Questionnaire& q) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  if (!q.title.empty()) out << YAML::Key << "title" << YAML::Value << q.title;
  out << YAML::Key << "scale" << YAML::Value << fmt::format("{}-{}", q.scale.min, q.scale.max);
  if (!q.score_labels.empty()) {
    out << YAML::Key << "score_labels" << YAML::Value << YAML::Flow << YAML::BeginMap;
    for (const auto& [v, label] : q.score_labels) out << YAML::Key << v << YAML::Value << label;
    out << YAML::EndMap;
  }
  if (q.demographics_explicit) {
    out << YAML::Key << "demographics" << YAML::Value << YAML::Flow << YAML::BeginMap;
    const std::pair<const char*, const std::string*> fields[] = {{"id", &q.demographics.id},
                                                                 {"age", &q.demographics.age},
                                                                 {"sex", &q.demographics.sex},
                                                                 {"stage", &q.demographics.stage}};
    for (const auto& [key, value] : fields)
      if (!value->empty()) out << YAML::Key << key << YAML::Value << *value;
    out << YAML::EndMap;
  }
  out << YAML::Key << "groups" << YAML::Value << YAML::BeginSeq;
  std::vector<std::string> reversed;
  for (const auto& g : q.groups) {
    out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << g.name << YAML::Key << "items" << YAML::Value
        << YAML::BeginSeq;
    for (const auto& i : g.items) {
      if (i.reversed) reversed.push_back(i.column);
      if (i.text.empty()) {
        out << i.column;
      } else {
        out << YAML::BeginMap << YAML::Key << i.column << YAML::Value << i.text << YAML::EndMap;
      }
    }
    out << YAML::EndSeq << YAML::EndMap;
  }
  out << YAML::EndSeq;
  if (!reversed.empty()) out << YAML::Key << "reverse" << YAML::Value << YAML::Flow << reversed;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

Questionnaire SampleQuestionnaire() {
  Questionnaire q;
  q.title = "Virtual museum visitor study (MOS, 1-5)";
  q.scale = {1, 5};
  q.score_labels = {{1, "Bad"}, {2, "Poor"}, {3, "Fair"}, {4, "Good"}, {5, "Excellent"}};
  q.demographics = {"respondent", "age", "sex", "stage"};
  q.demographics_explicit = true;
  q.groups = {
      {"Content presentation",
       {{"Q1", "The exhibits are presented clearly"},
        {"Q2", "The 3D models look like the real objects"},
        {"Q3", "The introductions to the exhibits are informative"},
        {"Q4", "Pictures, audio and video enrich the exhibits"}}},
      {"Function design",
       {{"Q5", "Moving through the halls is easy"},
        {"Q6", "Rotating and zooming the exhibits works well"},
        {"Q7", "The guide helps me find the exhibits I look for"},
        {"Q8", "Scenes and models load quickly"}}},
      {"Usage feeling",
       {{"Q9", "The virtual visit is enjoyable"},
        {"Q10", "I would recommend the virtual museum to others"},
        {"Q11", "The visit makes me want to see the real museum"}}},
  };
  return q;
}

}  // namespace vitrine::survey
