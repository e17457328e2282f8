#pragma once
// Each area of the CLI lives in its own cmd_<area>.cc and registers its
// subcommands here. Commands only parse options and call library code.
#include <CLI/CLI.hpp>

namespace vitrine::app {

void RegisterDemoCommand(CLI::App& app);
void RegisterCalibrateCommands(CLI::App& app);  // calibrate, rectify, split
void RegisterSynthCommand(CLI::App& app);
void RegisterStereoCommands(CLI::App& app);     // stereo (+ eval stereo via RegisterEvalCommands)
void RegisterEvalCommands(CLI::App& app);       // eval <stereo|detect|...>
void RegisterCloudCommands(CLI::App& app);      // reconstruct, filter, measure
void RegisterSurveyCommands(CLI::App& app);     // survey analyze
void RegisterTwinCommands(CLI::App& app);       // detect, mapping, yaw

}  // namespace vitrine::app
