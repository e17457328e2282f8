#pragma once
// Presenting a SurveyReport: the table printed on stdout, CSV tables and a JSON document.
#include <filesystem>
#include <string>
#include <vector>

#include "vitrine/survey/analysis.h"

namespace vitrine::survey {

// Human-readable report: header (source, scale, missing-answer statement), participants,
// per-item table (MOS, sd, 95% CI, counts, CITC, alpha if deleted), per-group reliability,
// notes and warnings.
std::string FormatReportTable(const SurveyReport& report);

// items.csv: one row per item; groups.csv: one row per group plus "Overall";
// participants.csv: one row per stage plus "all". Undefined numbers are empty cells.
std::string ItemsCsv(const SurveyReport& report);
std::string GroupsCsv(const SurveyReport& report);
std::string ParticipantsCsv(const SurveyReport& report);

// The whole report as JSON (undefined numbers are null).
std::string ReportJson(const SurveyReport& report);

// Writes items.csv, groups.csv, participants.csv, report.json and report.txt into `dir`
// (atomically, each file) and returns the paths written.
std::vector<std::filesystem::path> WriteReportFiles(const SurveyReport& report, const std::filesystem::path& dir);

}  // namespace vitrine::survey
