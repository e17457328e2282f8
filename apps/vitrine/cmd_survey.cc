// vitrine survey analyze | simulate: visitor questionnaires (MOS, Cronbach's alpha, charts).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/survey/analysis.h"
#include "vitrine/survey/charts.h"
#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/report.h"
#include "vitrine/survey/response_source.h"
#include "vitrine/survey/simulate.h"

namespace vitrine::app {

namespace {

void AddAnalyze(CLI::App* survey) {
  struct Args {
    std::string responses, groups, out, missing = "listwise", scale;
    std::vector<std::string> missing_tokens;
    bool percent = false, no_charts = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = survey->add_subcommand(
      "analyze", "Per-item MOS and score distribution, per-group Cronbach's alpha, CITC, alpha if deleted, "
                 "participant statistics; table on stdout, CSV/JSON and SVG/PNG charts with -o");
  cmd->add_option("responses", args->responses, "Responses: CSV, one row per respondent, one column per item")
      ->required();
  cmd->add_option("-g,--groups", args->groups, "Questionnaire structure (YAML: groups of items, scale, demographics)")
      ->required();
  cmd->add_option("-o,--out", args->out,
                  "Output folder for report.txt, items.csv, groups.csv, participants.csv, report.json and the "
                  "distribution_<group>.svg/.png charts (default: table on stdout only)");
  cmd->add_option("--missing", args->missing,
                  "Missing answers: listwise (drop respondents with any gap), groupwise (per group), pairwise "
                  "(pairwise-complete covariances)")
      ->capture_default_str()
      ->check(CLI::IsMember({"listwise", "groupwise", "group", "pairwise"}, CLI::ignore_case));
  cmd->add_option("--scale", args->scale, "Answer scale MIN-MAX, overrides the questionnaire's (default 1-5)");
  cmd->add_option("--missing-token", args->missing_tokens,
                  "Extra cell text meaning 'no answer' (besides empty, NA, N/A, NaN, -, ., missing); repeatable");
  cmd->add_flag("--percent", args->percent, "Charts show the share of answers (%) instead of counts");
  cmd->add_flag("--no-charts", args->no_charts, "With -o: write the tables only");
  cmd->callback([args] {
    survey::AnalysisOptions options;
    options.missing = survey::ParseMissingPolicy(args->missing);
    if (!args->scale.empty()) options.scale = survey::ParseScale(args->scale);
    for (const auto& t : args->missing_tokens) options.missing_tokens.push_back(t);
    survey::ChartOptions chart_options;
    chart_options.percent = args->percent;
    options.Check();
    chart_options.Check();

    const survey::Questionnaire questionnaire = survey::ReadQuestionnaire(args->groups);
    const auto source = survey::OpenResponseSource(args->responses);
    const survey::SurveyReport report = survey::AnalyzeSurvey(source->Read(), questionnaire, options);
    std::fputs(survey::FormatReportTable(report).c_str(), stdout);
    std::fflush(stdout);
    for (const auto& w : report.warnings) spdlog::warn("{}: {}", report.source, w);
    if (args->out.empty()) {
      spdlog::info("use -o DIR to write the CSV/JSON tables and the SVG/PNG charts");
      return;
    }
    std::vector<std::filesystem::path> written = survey::WriteReportFiles(report, args->out);
    if (!args->no_charts) {
      for (auto& p : survey::WriteDistributionCharts(report, args->out, chart_options)) written.push_back(p);
    }
    spdlog::info("wrote {} files to {}", written.size(), args->out);
    for (const auto& p : written) spdlog::debug("  {}", p.string());
  });
}

void AddSimulate(CLI::App* survey) {
  struct Args {
    std::string out, groups, write_groups;
    survey::SimulationOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = survey->add_subcommand(
      "simulate", "Generate plausible, correlated questionnaire answers (seeded) for demos and tests");
  cmd->add_option("-o,--out", args->out, "Responses CSV to write")->required();
  cmd->add_option("-g,--groups", args->groups,
                  "Questionnaire YAML (default: the built-in 11-item museum study, as data/survey/groups.yaml)");
  cmd->add_option("--write-groups", args->write_groups, "Also write the questionnaire used as YAML");
  cmd->add_option("-n,--respondents", args->options.respondents, "Number of respondents")->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "Random seed (same seed, same file)")->capture_default_str();
  cmd->add_option("--stages", args->options.stages, "Study stages (respondents split evenly)")->capture_default_str();
  cmd->add_option("--missing-rate", args->options.missing_rate, "Probability that an answer is left empty")
      ->capture_default_str();
  cmd->add_option("--noise", args->options.item_noise,
                  "Item noise relative to the group factor (larger = lower alpha)")
      ->capture_default_str();
  cmd->callback([args] {
    args->options.Check();
    const survey::Questionnaire q =
        args->groups.empty() ? survey::SampleQuestionnaire() : survey::ReadQuestionnaire(args->groups);
    WriteFileAtomically(args->out, survey::SimulateResponsesCsv(q, args->options));
    spdlog::info("wrote {} simulated respondents ({} items) to {}", args->options.respondents, q.AllItems().size(),
                 args->out);
    if (!args->write_groups.empty()) {
      WriteFileAtomically(args->write_groups, survey::QuestionnaireToYaml(q));
      spdlog::info("wrote the questionnaire to {}", args->write_groups);
    }
  });
}

}  // namespace

void RegisterSurveyCommands(CLI::App& app) {
  CLI::App* survey = GetOrAddSubcommand(app, "survey", "Visitor studies: MOS questionnaires, reliability, charts");
  AddAnalyze(survey);
  AddSimulate(survey);
}

}  // namespace vitrine::app
