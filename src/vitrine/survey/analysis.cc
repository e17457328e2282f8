#include "vitrine/survey/analysis.h"

#include <fmt/format.h>

#include <algorithm>
#include <boost/math/distributions/students_t.hpp>
#include <charconv>
#include <cmath>
#include <limits>
#include <set>

#include "vitrine/core/error.h"

namespace vitrine::survey {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

std::optional<double> ParseNumber(const std::string& text) {
  double v = 0;
  const char* first = text.data();
  if (!text.empty() && text[0] == '+') ++first;
  const auto [end, ec] = std::from_chars(first, text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

struct MeanSd {
  int n = 0;
  double mean = kNaN, sd = kNaN;
};

MeanSd Describe(const std::vector<double>& values) {
  MeanSd d;
  d.n = static_cast<int>(values.size());
  if (d.n == 0) return d;
  double s = 0;
  for (double v : values) s += v;
  d.mean = s / d.n;
  if (d.n < 2) return d;
  double ss = 0;
  for (double v : values) ss += (v - d.mean) * (v - d.mean);
  d.sd = std::sqrt(ss / (d.n - 1));
  return d;
}

enum class Sex { kMale, kFemale, kOther, kUnknown };

Sex ParseSex(const std::string& cell, bool missing) {
  if (missing) return Sex::kUnknown;
  static const std::set<std::string> kMale = {"m", "male", "man", "men", "boy", "\xE7\x94\xB7"};  // 男
  static const std::set<std::string> kFemale = {"f", "w", "female", "woman", "women", "girl", "\xE5\xA5\xB3"};  // 女
  const std::string s = Lower(Trim(cell));
  if (kMale.count(s)) return Sex::kMale;
  if (kFemale.count(s)) return Sex::kFemale;
  return Sex::kOther;
}

// Finds a demographic column: explicit names must exist; defaults are matched case-insensitively.
int FindDemographic(const RawResponses& raw, const std::string& name, bool explicit_name,
                    std::initializer_list<const char*> defaults, const char* what) {
  if (explicit_name) {
    if (name.empty()) return -1;
    const int idx = raw.ColumnIndex(name);
    if (idx < 0) {
      throw InputError(raw.source, fmt::format("{} column '{}' (named in the questionnaire) is not in the responses",
                                               what, name));
    }
    return idx;
  }
  for (const char* d : defaults)
    for (std::size_t c = 0; c < raw.columns.size(); ++c)
      if (Lower(raw.columns[c]) == d) return static_cast<int>(c);
  return -1;
}

}  // namespace

const char* MissingPolicyName(MissingPolicy p) {
  switch (p) {
    case MissingPolicy::kListwise: return "listwise";
    case MissingPolicy::kGroupwise: return "groupwise";
    case MissingPolicy::kPairwise: return "pairwise";
  }
  return "?";
}

MissingPolicy ParseMissingPolicy(const std::string& text) {
  const std::string t = Lower(text);
  if (t == "listwise") return MissingPolicy::kListwise;
  if (t == "groupwise" || t == "group") return MissingPolicy::kGroupwise;
  if (t == "pairwise") return MissingPolicy::kPairwise;
  throw OptionsError(fmt::format("unknown missing-answer policy '{}' (listwise, groupwise or pairwise)", text));
}

void AnalysisOptions::Check() const {
  ProblemList p("survey analysis options");
  if (scale) {
    p.Require(scale->max > scale->min, "scale maximum must exceed the minimum");
    p.Require(scale->Points() <= 101, "scale has more than 101 points");
  }
  p.ThrowIfAny();
}

double ParticipantStats::MaleToFemale() const { return female > 0 ? static_cast<double>(male) / female : kNaN; }

SurveyReport AnalyzeSurvey(const RawResponses& raw, const Questionnaire& q, const AnalysisOptions& options) {
  options.Check();
  const std::string& src = raw.source;
  SurveyReport rep;
  rep.title = q.title;
  rep.source = src;
  rep.scale = options.scale.value_or(q.scale);
  rep.missing = options.missing;
  for (int s = rep.scale.min; s <= rep.scale.max; ++s) {
    Questionnaire tmp = q;
    tmp.scale = rep.scale;
    rep.score_labels.push_back(tmp.ScoreLabel(s));
  }

  // Columns.
  const std::vector<const Item*> items = q.AllItems();
  const int k = static_cast<int>(items.size());
  std::vector<int> col(k);
  std::vector<std::string> group_of(k);
  {
    int idx = 0;
    for (const auto& g : q.groups)
      for (std::size_t i = 0; i < g.items.size(); ++i) group_of[idx++] = g.name;
  }
  for (int i = 0; i < k; ++i) {
    col[i] = raw.ColumnIndex(items[i]->column);
    if (col[i] < 0) {
      std::string list;
      for (const auto& c : raw.columns) list += (list.empty() ? "" : ", ") + c;
      throw InputError(src, fmt::format("item column '{}' (group '{}') is not in the responses; columns are: {}",
                                        items[i]->column, group_of[i], list));
    }
  }
  const bool ex = q.demographics_explicit;
  int id_col = FindDemographic(raw, q.demographics.id, ex, {"id", "respondent"}, "id");
  int age_col = FindDemographic(raw, q.demographics.age, ex, {"age"}, "age");
  int sex_col = FindDemographic(raw, q.demographics.sex, ex, {"sex", "gender"}, "sex");
  int stage_col = FindDemographic(raw, q.demographics.stage, ex, {"stage", "group"}, "stage");
  for (int i = 0; i < k; ++i) {
    for (int* d : {&id_col, &age_col, &sex_col, &stage_col}) {
      if (col[i] != *d) continue;
      // A guessed demographic column that is really an item is simply not a demographic.
      if (!ex) {
        *d = -1;
        continue;
      }
      throw InputError(src, fmt::format("column '{}' is used both as an item and as a demographic column",
                                        items[i]->column));
    }
  }
  rep.has_age = age_col >= 0;
  rep.has_sex = sex_col >= 0;
  rep.has_stage = stage_col >= 0;

  const int n_read = static_cast<int>(raw.rows.size());
  rep.respondents_read = n_read;
  if (n_read == 0) throw InputError(src, "no responses (the file has only a header line)");

  std::set<std::string> missing_tokens;
  for (const auto& t : options.missing_tokens) missing_tokens.insert(Lower(Trim(t)));
  auto is_missing = [&](const std::string& cell) { return missing_tokens.count(Lower(Trim(cell))) > 0; };
  auto row_name = [&](int r) {
    const auto& row = raw.rows[r];
    if (id_col >= 0 && !Trim(row.cells[id_col]).empty()) {
      return fmt::format("{} (respondent {})", row.label, Trim(row.cells[id_col]));
    }
    return row.label;
  };

  // Scores: as answered, and recoded (reversed items) for reliability and group MOS.
  ScoreRows answered(n_read, std::vector<double>(k, kNaN)), recoded = answered;
  for (int r = 0; r < n_read; ++r) {
    for (int i = 0; i < k; ++i) {
      const std::string cell = Trim(raw.rows[r].cells[col[i]]);
      if (is_missing(cell)) continue;
      const std::optional<double> v = ParseNumber(cell);
      if (!v) {
        throw InputError(src, fmt::format("{}, column {}: '{}' is not a score (expected {}..{} or empty)", row_name(r),
                                          items[i]->column, cell, rep.scale.min, rep.scale.max));
      }
      if (*v != std::round(*v)) {
        throw InputError(src, fmt::format("{}, column {}: '{}' is not a whole score on the {}-{} scale", row_name(r),
                                          items[i]->column, cell, rep.scale.min, rep.scale.max));
      }
      if (std::abs(*v) > 1e6 || !rep.scale.Contains(static_cast<int>(*v))) {  // range first: the cast needs it
        throw InputError(src, fmt::format("{}, column {}: {} is outside the scale {}-{}", row_name(r), items[i]->column,
                                          cell, rep.scale.min, rep.scale.max));
      }
      answered[r][i] = *v;
      recoded[r][i] = items[i]->reversed ? rep.scale.min + rep.scale.max - *v : *v;
    }
  }
  std::vector<int> missing_count(k, 0);
  for (int i = 0; i < k; ++i) {
    for (int r = 0; r < n_read; ++r) missing_count[i] += std::isnan(answered[r][i]);
    if (missing_count[i] == n_read) {
      throw InputError(src, fmt::format("column {} (group '{}') has no answers: all {} respondents left it empty",
                                        items[i]->column, group_of[i], n_read));
    }
  }
  auto complete_on = [&](int r, int first, int count) {
    for (int i = first; i < first + count; ++i)
      if (std::isnan(answered[r][i])) return false;
    return true;
  };
  std::vector<int> complete;
  for (int r = 0; r < n_read; ++r)
    if (complete_on(r, 0, k)) complete.push_back(r);
  rep.respondents_complete = static_cast<int>(complete.size());
  const int n_incomplete = n_read - rep.respondents_complete;

  if (n_read < 2) {
    throw InputError(src, "only 1 respondent: means, standard deviations and Cronbach's alpha need at least 2");
  }
  const bool listwise = options.missing == MissingPolicy::kListwise;
  if (listwise && rep.respondents_complete < 2) {
    throw InputError(src, fmt::format("only {} of {} respondents answered every item, so listwise deletion leaves "
                                      "fewer than the 2 needed for Cronbach's alpha (try --missing pairwise)",
                                      rep.respondents_complete, n_read));
  }

  // Rows behind the item statistics.
  std::vector<int> all_rows(n_read);
  for (int r = 0; r < n_read; ++r) all_rows[r] = r;
  const std::vector<int>& item_rows = listwise ? complete : all_rows;
  rep.respondents_analysed = listwise ? rep.respondents_complete : n_read;

  if (n_incomplete == 0) {
    rep.missing_statement = fmt::format("No missing answers: all {} respondents are analysed.", n_read);
  } else if (listwise) {
    rep.missing_statement = fmt::format(
        "Listwise deletion: {} of {} respondents left at least one item unanswered and were removed; every statistic "
        "uses the {} complete respondents.",
        n_incomplete, n_read, rep.respondents_complete);
    if (n_incomplete * 5 > n_read) {
      rep.warnings.push_back(fmt::format("listwise deletion removed {:.0f}% of the respondents; consider --missing "
                                         "pairwise or groupwise",
                                         100.0 * n_incomplete / n_read));
    }
  } else if (options.missing == MissingPolicy::kGroupwise) {
    rep.missing_statement = fmt::format(
        "Groupwise deletion: {} of {} respondents left items unanswered; each group's reliability uses the "
        "respondents who answered all of its items, item statistics use every available answer.",
        n_incomplete, n_read);
  } else {
    rep.missing_statement = fmt::format(
        "Pairwise deletion: {} of {} respondents left items unanswered; covariances use every pair of answers "
        "available, item statistics every available answer.",
        n_incomplete, n_read);
  }

  // Items.
  for (int i = 0; i < k; ++i) {
    ItemStats st;
    st.column = items[i]->column;
    st.text = items[i]->text;
    st.group = group_of[i];
    st.reversed = items[i]->reversed;
    st.missing = missing_count[i];
    st.counts.assign(rep.scale.Points(), 0);
    std::vector<double> values;
    for (int r : item_rows) {
      if (std::isnan(answered[r][i])) continue;
      values.push_back(answered[r][i]);
      ++st.counts[static_cast<int>(answered[r][i]) - rep.scale.min];
    }
    const MeanSd d = Describe(values);
    st.n = d.n;
    st.mean = d.mean;
    st.sd = d.sd;
    st.ci_low = st.ci_high = kNaN;
    if (d.n >= 2) {
      const double t = boost::math::quantile(boost::math::students_t_distribution<double>(d.n - 1.0), 0.975);
      const double half = t * d.sd / std::sqrt(static_cast<double>(d.n));
      st.ci_low = d.mean - half;
      st.ci_high = d.mean + half;
    }
    st.citc = st.alpha_if_deleted = kNaN;
    rep.items.push_back(std::move(st));
  }

  // Reliability of items [first, first+count) as one scale.
  auto analyse = [&](const std::string& name, int first, int count, bool required) {
    GroupStats g;
    g.name = name;
    for (int i = first; i < first + count; ++i) g.items.push_back(items[i]->column);
    // Listwise: the respondents who answered every item of the questionnaire; groupwise: those who
    // answered every item of this group; pairwise: everyone with an answer in the group.
    auto any_answer = [&](int r) {
      for (int i = first; i < first + count; ++i)
        if (!std::isnan(answered[r][i])) return true;
      return false;
    };
    std::vector<int> rows;
    for (int r = 0; r < n_read; ++r) {
      const bool use = options.missing == MissingPolicy::kPairwise   ? any_answer(r)
                       : options.missing == MissingPolicy::kGroupwise ? complete_on(r, first, count)
                                                                      : complete_on(r, 0, k);
      if (use) rows.push_back(r);
    }
    ScoreRows data;
    for (int r : rows) data.emplace_back(recoded[r].begin() + first, recoded[r].begin() + first + count);
    SymMatrix cov;
    int n = static_cast<int>(rows.size());
    if (options.missing == MissingPolicy::kPairwise) {
      cov = PairwiseCovariance(data, &n);
      for (int i = 0; i < count; ++i)
        for (int j = i; j < count; ++j)
          if (std::isnan(cov(i, j))) {
            const std::string what = i == j ? fmt::format("item {}", items[first + i]->column)
                                            : fmt::format("items {} and {}", items[first + i]->column,
                                                          items[first + j]->column);
            throw InputError(src, fmt::format("{}: fewer than 2 respondents answered {}, so its covariance is "
                                              "undefined",
                                              name, what));
          }
    } else {
      if (n < 2) {
        if (!required) {
          g.n = n;
          g.reliability.items = count;
          g.reliability.respondents = n;
          g.reliability.alpha = g.reliability.standardized_alpha = g.reliability.alpha_ci_low =
              g.reliability.alpha_ci_high = g.reliability.mean_inter_item_correlation = kNaN;
          g.reliability.citc.assign(count, kNaN);
          g.reliability.alpha_if_deleted.assign(count, kNaN);
          g.reliability.notes.push_back(fmt::format("only {} respondent(s) answered every item", n));
          g.mos = g.mos_sd = kNaN;
          return g;
        }
        throw InputError(src, fmt::format("group '{}': only {} respondent(s) answered all of its items; Cronbach's "
                                          "alpha needs at least 2 (try --missing pairwise)",
                                          name, n));
      }
      cov = Covariance(data);
    }
    g.n = n;
    g.reliability = AnalyzeReliability(cov, n, g.items);
    std::vector<double> person_means;
    for (const auto& row : data) {
      double s = 0;
      int m = 0;
      for (double v : row)
        if (!std::isnan(v)) s += v, ++m;
      if (m > 0) person_means.push_back(s / m);
    }
    const MeanSd d = Describe(person_means);
    g.mos = d.mean;
    g.mos_sd = d.sd;
    return g;
  };

  int first = 0;
  for (const auto& group : q.groups) {
    const int count = static_cast<int>(group.items.size());
    GroupStats g = analyse(group.name, first, count, true);
    for (int i = 0; i < count; ++i) {
      rep.items[first + i].citc = g.reliability.citc[i];
      rep.items[first + i].alpha_if_deleted = g.reliability.alpha_if_deleted[i];
    }
    rep.groups.push_back(std::move(g));
    first += count;
  }
  rep.overall = analyse("Overall", 0, k, options.missing != MissingPolicy::kGroupwise);

  // Participants per stage, then all.
  std::vector<std::string> stage_names;
  std::vector<int> stage_of(n_read, 0);
  if (stage_col >= 0) {
    for (int r = 0; r < n_read; ++r) {
      const std::string cell = Trim(raw.rows[r].cells[stage_col]);
      const std::string s = is_missing(cell) ? "(none)" : cell;
      auto it = std::find(stage_names.begin(), stage_names.end(), s);
      if (it == stage_names.end()) it = stage_names.insert(stage_names.end(), s);
      stage_of[r] = static_cast<int>(it - stage_names.begin());
    }
  }
  std::vector<bool> analysed(n_read, false);
  for (int r : item_rows)
    for (int i = 0; i < k; ++i)
      if (!std::isnan(answered[r][i])) analysed[r] = true;
  std::vector<double> ages(n_read, kNaN);
  if (age_col >= 0) {
    for (int r = 0; r < n_read; ++r) {
      const std::string cell = Trim(raw.rows[r].cells[age_col]);
      if (is_missing(cell)) continue;
      const std::optional<double> v = ParseNumber(cell);
      if (!v || *v < 0 || *v > 130) {
        throw InputError(src, fmt::format("{}, column {}: '{}' is not an age in years (0-130)", row_name(r),
                                          raw.columns[age_col], cell));
      }
      ages[r] = *v;
    }
  }
  const int n_stages = static_cast<int>(stage_names.size());
  for (int s = 0; s <= n_stages; ++s) {
    const bool total = s == n_stages;
    if (total && n_stages == 1) break;  // one stage: its row is the total
    ParticipantStats p;
    p.stage = total ? "all" : stage_names[s];
    std::vector<double> stage_ages;
    for (int r = 0; r < n_read; ++r) {
      if (!total && stage_of[r] != s) continue;
      ++p.n;
      p.analysed += analysed[r];
      if (!std::isnan(ages[r])) stage_ages.push_back(ages[r]);
      if (sex_col >= 0) {
        const std::string& cell = raw.rows[r].cells[sex_col];
        switch (ParseSex(cell, is_missing(cell))) {
          case Sex::kMale: ++p.male; break;
          case Sex::kFemale: ++p.female; break;
          case Sex::kOther: ++p.other; break;
          case Sex::kUnknown: ++p.unknown; break;
        }
      } else {
        ++p.unknown;
      }
    }
    const MeanSd a = Describe(stage_ages);
    p.age_n = a.n;
    p.age_mean = a.mean;
    p.age_sd = a.sd;
    rep.participants.push_back(std::move(p));
  }

  if (rep.respondents_analysed < 30) {
    rep.warnings.push_back(fmt::format("only {} respondents analysed: alpha and MOS are imprecise (see the 95% "
                                       "intervals)",
                                       rep.respondents_analysed));
  }
  return rep;
}

}  // namespace vitrine::survey
