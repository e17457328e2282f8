#include "commands.h"
namespace vitrine::app {
void RegisterCalibrateCommands(CLI::App& app) { (void)app; }
}  // namespace vitrine::app
