#include "commands.h"
namespace vitrine::app {
void RegisterSynthCommand(CLI::App& app) { (void)app; }
}  // namespace vitrine::app
