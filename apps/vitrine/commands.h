#pragma once
// Each area of the CLI lives in its own cmd_<area>.cc and registers its
// subcommands here. Commands only parse options and call library code.
#include <CLI/CLI.hpp>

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

}  // namespace vitrine::app
