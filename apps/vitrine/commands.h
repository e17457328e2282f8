#pragma once
// Each area of the CLI lives in its own cmd_<area>.cc and registers its
// subcommands here. Commands only parse options and call library code.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "vitrine/core/error.h"

namespace vitrine::app {

// Returns the subcommand `name` of `parent`, creating it on first use, so that
// several areas can add to one group (e.g. `vitrine eval stereo`, `vitrine eval detect`).
inline CLI::App* GetOrAddSubcommand(CLI::App& parent, const std::string& name, const std::string& description) {
  for (CLI::App* sub : parent.get_subcommands({})) {
    if (sub->get_name() == name) return sub;
  }
  CLI::App* sub = parent.add_subcommand(name, description);
  sub->require_subcommand(1);
  return sub;
}

// "a,b,,c" -> {a, b, c} (empty items dropped).
inline std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// Exactly `count` comma-separated numbers for `option` ("fx,fy,cx,cy"); OptionsError naming it otherwise.
inline std::vector<double> ParseNumbers(const std::string& text, const std::string& option, std::size_t count,
                                        const std::string& form) {
  std::vector<double> v;
  for (const std::string& item : SplitList(text)) {
    std::size_t used = 0;
    try {
      v.push_back(std::stod(item, &used));
    } catch (...) {
      used = 0;
    }
    if (used != item.size()) throw OptionsError(fmt::format("{}: '{}' is not a number", option, item));
    if (!std::isfinite(v.back())) throw OptionsError(fmt::format("{}: '{}' is not a finite number", option, item));
  }
  if (v.size() != count) throw OptionsError(fmt::format("{} needs {}", option, form));
  return v;
}

void RegisterDemoCommand(CLI::App& app);
void RegisterCalibrateCommands(CLI::App& app);  // calibrate, rectify, split
void RegisterSynthCommand(CLI::App& app);
void RegisterStereoCommands(CLI::App& app);     // stereo (+ eval stereo via RegisterEvalCommands)
void RegisterEvalCommands(CLI::App& app);       // eval <stereo|detect|...>
void RegisterCloudCommands(CLI::App& app);      // reconstruct, filter, mesh, measure
void RegisterSurveyCommands(CLI::App& app);     // survey analyze
void RegisterTwinCommands(CLI::App& app);       // mapping, yaw, twin
void RegisterEvalStereoCommand(CLI::App& app);  // eval stereo
void RegisterDetectCommands(CLI::App& app);     // detect, eval detect, dataset convert|filter
void RegisterRenderCommand(CLI::App& app);      // render (pictures of clouds and meshes)
void RegisterEvalTrajCommand(CLI::App& app);    // eval traj (ATE / RPE as evo)
void RegisterServeCommand(CLI::App& app);       // serve (museum + twin server)
void RegisterSlamCommand(CLI::App& app);        // slam (stereo / RGB-D visual SLAM)

}  // namespace vitrine::app
