#include "vitrine/survey/report.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "vitrine/core/file_util.h"
#include "vitrine/survey/response_source.h"

namespace vitrine::survey {

namespace {

std::string Num(double v, int decimals) { return std::isnan(v) ? "n/a" : fmt::format("{:.{}f}", v, decimals); }
std::string CsvNum(double v, int decimals) { return std::isnan(v) ? "" : fmt::format("{:.{}f}", v, decimals); }
std::string Interval(double lo, double hi, int decimals) {
  if (std::isnan(lo) || std::isnan(hi)) return "n/a";
  return fmt::format("[{:.{}f}, {:.{}f}]", lo, decimals, hi, decimals);
}

// Display width of UTF-8 text (code points; good enough for Latin and for aligning CJK roughly).
std::size_t Width(const std::string& s) {
  std::size_t w = 0;
  for (unsigned char c : s) w += (c & 0xC0) != 0x80;
  return w;
}

// Plain-text table: first `left` columns left-aligned, the rest right-aligned (the last one
// left-aligned too when `last_left`: free text).
std::string Table(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows,
                  std::size_t left, bool last_left = false) {
  std::vector<std::size_t> width(header.size(), 0);
  auto measure = [&](const std::vector<std::string>& r) {
    for (std::size_t c = 0; c < r.size(); ++c) width[c] = std::max(width[c], Width(r[c]));
  };
  measure(header);
  for (const auto& r : rows) measure(r);
  auto line = [&](const std::vector<std::string>& r) {
    std::string out;
    for (std::size_t c = 0; c < r.size(); ++c) {
      const std::string pad(width[c] - Width(r[c]), ' ');
      const bool last = c + 1 == r.size();
      out += c < left || (last && last_left) ? r[c] + (last ? "" : pad) : pad + r[c];
      if (!last) out += "  ";
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    return out + "\n";
  };
  std::string out = line(header);
  std::size_t total = 0;
  for (std::size_t w : width) total += w + 2;
  out += std::string(total - 2, '-') + "\n";
  for (const auto& r : rows) out += line(r);
  return out;
}

std::string Ratio(const ParticipantStats& p) {
  if (p.male + p.female == 0) return "n/a";
  return fmt::format("{}:{}", p.male, p.female);
}

nlohmann::json JNum(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }

nlohmann::json GroupJson(const GroupStats& g) {
  const ReliabilityResult& r = g.reliability;
  nlohmann::json j = {{"name", g.name},
                      {"items", g.items},
                      {"respondents", g.n},
                      {"alpha", JNum(r.alpha)},
                      {"alpha_ci95", {JNum(r.alpha_ci_low), JNum(r.alpha_ci_high)}},
                      {"standardized_alpha", JNum(r.standardized_alpha)},
                      {"mean_inter_item_correlation", JNum(r.mean_inter_item_correlation)},
                      {"verdict", VerdictName(r.verdict)},
                      {"mos", JNum(g.mos)},
                      {"mos_sd", JNum(g.mos_sd)},
                      {"notes", r.notes}};
  nlohmann::json per_item = nlohmann::json::array();
  for (std::size_t i = 0; i < g.items.size(); ++i) {
    per_item.push_back({{"item", g.items[i]},
                        {"citc", JNum(r.citc[i])},
                        {"alpha_if_deleted", JNum(r.alpha_if_deleted[i])}});
  }
  j["item_total"] = per_item;
  return j;
}

}  // namespace

std::string FormatReportTable(const SurveyReport& rep) {
  std::string out;
  if (!rep.title.empty()) out += rep.title + "\n";
  out += fmt::format("Responses: {}  (scale {}-{}, {} respondents read, {} complete, {} analysed)\n", rep.source,
                     rep.scale.min, rep.scale.max, rep.respondents_read, rep.respondents_complete,
                     rep.respondents_analysed);
  out += fmt::format("Missing answers: {}\n\n", rep.missing_statement);

  if (rep.has_age || rep.has_sex || rep.has_stage) {
    out += "Participants\n";
    std::vector<std::vector<std::string>> rows;
    for (const auto& p : rep.participants) {
      rows.push_back({p.stage, std::to_string(p.n), std::to_string(p.analysed), Num(p.age_mean, 1), Num(p.age_sd, 1),
                      std::to_string(p.male), std::to_string(p.female), std::to_string(p.other),
                      std::to_string(p.unknown), Ratio(p)});
    }
    out += Table({"stage", "n", "analysed", "age mean", "age sd", "male", "female", "other", "unknown", "M:F"}, rows,
                 1);
    out += "\n";
  }

  out += "Items (MOS = mean score; sd with n-1; CITC = corrected item-total correlation within the group)\n";
  std::vector<std::string> header = {"group", "item", "n", "MOS", "sd", "95% CI"};
  for (int s = rep.scale.min; s <= rep.scale.max; ++s) header.push_back(std::to_string(s));
  header.insert(header.end(), {"CITC", "alpha if del.", "question"});
  std::vector<std::vector<std::string>> rows;
  for (const auto& it : rep.items) {
    std::vector<std::string> r = {it.group, it.column + (it.reversed ? " (R)" : ""), std::to_string(it.n),
                                  Num(it.mean, 2), Num(it.sd, 2), Interval(it.ci_low, it.ci_high, 2)};
    for (int c : it.counts) r.push_back(std::to_string(c));
    r.insert(r.end(), {Num(it.citc, 3), Num(it.alpha_if_deleted, 3), it.text});
    rows.push_back(std::move(r));
  }
  out += Table(header, rows, 2, /*last_left=*/true);
  if (std::any_of(rep.items.begin(), rep.items.end(), [](const ItemStats& i) { return i.reversed; })) {
    out += "(R) reverse-worded: counts and MOS as answered; reliability uses the recoded score.\n";
  }
  out += "\n";

  out += "Reliability (Cronbach's alpha; verdict: >= 0.8 high, 0.7-0.8 good, 0.6-0.7 acceptable, < 0.6 poor)\n";
  rows.clear();
  auto group_row = [&](const GroupStats& g) {
    const ReliabilityResult& r = g.reliability;
    rows.push_back({g.name, std::to_string(g.items.size()), std::to_string(g.n), Num(r.alpha, 3),
                    Interval(r.alpha_ci_low, r.alpha_ci_high, 3), Num(r.standardized_alpha, 3),
                    Num(r.mean_inter_item_correlation, 3), VerdictName(r.verdict), Num(g.mos, 2), Num(g.mos_sd, 2)});
  };
  for (const auto& g : rep.groups) group_row(g);
  group_row(rep.overall);
  out += Table({"group", "items", "n", "alpha", "95% CI (Feldt)", "std. alpha", "mean r", "verdict", "MOS", "sd"},
               rows, 1);

  std::vector<std::string> notes;
  for (const auto& g : rep.groups)
    for (const auto& n : g.reliability.notes) notes.push_back(g.name + ": " + n);
  for (const auto& n : rep.overall.reliability.notes) notes.push_back("Overall: " + n);
  if (!notes.empty() || !rep.warnings.empty()) {
    out += "\nNotes\n";
    for (const auto& n : notes) out += "  - " + n + "\n";
    for (const auto& w : rep.warnings) out += "  - warning: " + w + "\n";
  }
  return out;
}

std::string ItemsCsv(const SurveyReport& rep) {
  std::vector<std::string> header = {"group", "item", "question", "reversed", "n", "missing", "mos", "sd",
                                     "ci95_low", "ci95_high"};
  for (int s = rep.scale.min; s <= rep.scale.max; ++s) header.push_back(fmt::format("count_{}", s));
  header.insert(header.end(), {"citc", "alpha_if_deleted"});
  std::vector<std::vector<std::string>> rows;
  for (const auto& it : rep.items) {
    std::vector<std::string> r = {it.group,          it.column,        it.text,           it.reversed ? "1" : "0",
                                  std::to_string(it.n), std::to_string(it.missing), CsvNum(it.mean, 4),
                                  CsvNum(it.sd, 4),  CsvNum(it.ci_low, 4), CsvNum(it.ci_high, 4)};
    for (int c : it.counts) r.push_back(std::to_string(c));
    r.insert(r.end(), {CsvNum(it.citc, 4), CsvNum(it.alpha_if_deleted, 4)});
    rows.push_back(std::move(r));
  }
  return ToCsv(header, rows);
}

std::string GroupsCsv(const SurveyReport& rep) {
  std::vector<std::vector<std::string>> rows;
  auto add = [&](const GroupStats& g) {
    const ReliabilityResult& r = g.reliability;
    std::string items;
    for (const auto& i : g.items) items += (items.empty() ? "" : " ") + i;
    rows.push_back({g.name, items, std::to_string(g.items.size()), std::to_string(g.n), CsvNum(r.alpha, 4),
                    CsvNum(r.alpha_ci_low, 4), CsvNum(r.alpha_ci_high, 4), CsvNum(r.standardized_alpha, 4),
                    CsvNum(r.mean_inter_item_correlation, 4), VerdictName(r.verdict), CsvNum(g.mos, 4),
                    CsvNum(g.mos_sd, 4)});
  };
  for (const auto& g : rep.groups) add(g);
  add(rep.overall);
  return ToCsv({"group", "items", "k", "n", "alpha", "alpha_ci95_low", "alpha_ci95_high", "standardized_alpha",
                "mean_inter_item_r", "verdict", "mos", "mos_sd"},
               rows);
}

std::string ParticipantsCsv(const SurveyReport& rep) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& p : rep.participants) {
    rows.push_back({p.stage, std::to_string(p.n), std::to_string(p.analysed), std::to_string(p.age_n),
                    CsvNum(p.age_mean, 2), CsvNum(p.age_sd, 2), std::to_string(p.male), std::to_string(p.female),
                    std::to_string(p.other), std::to_string(p.unknown), CsvNum(p.MaleToFemale(), 4)});
  }
  return ToCsv({"stage", "n", "analysed", "age_n", "age_mean", "age_sd", "male", "female", "other", "unknown",
                "male_to_female"},
               rows);
}

std::string ReportJson(const SurveyReport& rep) {
  nlohmann::json j;
  j["title"] = rep.title;
  j["source"] = rep.source;
  j["scale"] = {{"min", rep.scale.min}, {"max", rep.scale.max}, {"labels", rep.score_labels}};
  j["missing"] = {{"policy", MissingPolicyName(rep.missing)},
                  {"respondents_read", rep.respondents_read},
                  {"respondents_complete", rep.respondents_complete},
                  {"respondents_analysed", rep.respondents_analysed},
                  {"statement", rep.missing_statement}};
  nlohmann::json items = nlohmann::json::array();
  for (const auto& it : rep.items) {
    nlohmann::json counts = nlohmann::json::object();
    for (std::size_t c = 0; c < it.counts.size(); ++c) counts[std::to_string(rep.scale.min + c)] = it.counts[c];
    items.push_back({{"item", it.column},
                     {"question", it.text},
                     {"group", it.group},
                     {"reversed", it.reversed},
                     {"n", it.n},
                     {"missing", it.missing},
                     {"mos", JNum(it.mean)},
                     {"sd", JNum(it.sd)},
                     {"mos_ci95", {JNum(it.ci_low), JNum(it.ci_high)}},
                     {"counts", counts},
                     {"citc", JNum(it.citc)},
                     {"alpha_if_deleted", JNum(it.alpha_if_deleted)}});
  }
  j["items"] = items;
  nlohmann::json groups = nlohmann::json::array();
  for (const auto& g : rep.groups) groups.push_back(GroupJson(g));
  j["groups"] = groups;
  j["overall"] = GroupJson(rep.overall);
  nlohmann::json parts = nlohmann::json::array();
  for (const auto& p : rep.participants) {
    parts.push_back({{"stage", p.stage},
                     {"n", p.n},
                     {"analysed", p.analysed},
                     {"age", {{"n", p.age_n}, {"mean", JNum(p.age_mean)}, {"sd", JNum(p.age_sd)}}},
                     {"sex", {{"male", p.male}, {"female", p.female}, {"other", p.other}, {"unknown", p.unknown}}},
                     {"male_to_female", JNum(p.MaleToFemale())}});
  }
  j["participants"] = parts;
  j["warnings"] = rep.warnings;
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

std::vector<std::filesystem::path> WriteReportFiles(const SurveyReport& rep, const std::filesystem::path& dir) {
  EnsureDirectory(dir);
  const std::pair<const char*, std::string> files[] = {{"report.txt", FormatReportTable(rep)},
                                                       {"items.csv", ItemsCsv(rep)},
                                                       {"groups.csv", GroupsCsv(rep)},
                                                       {"participants.csv", ParticipantsCsv(rep)},
                                                       {"report.json", ReportJson(rep)}};
  std::vector<std::filesystem::path> written;
  for (const auto& [name, content] : files) {
    written.push_back(dir / name);
    WriteFileAtomically(written.back(), content);
  }
  return written;
}

}  // namespace vitrine::survey
