// `vitrine demo`: the main job on built-in sample data (grows as parts land).
#include <CLI/CLI.hpp>

#include "commands.h"

namespace vitrine::app {
void RegisterDemoCommand(CLI::App& app) { (void)app; }
}  // namespace vitrine::app
