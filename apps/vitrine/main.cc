// vitrine: stereo capture -> S-ELAS -> dense reconstruction -> digital twin.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/logging.h"

int main(int argc, char** argv) {
  CLI::App app{"Vitrine: dense 3D models and digital twins from a stereo camera"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "vitrine 0.1.0");
  bool quiet = false;
  int verbose = 0;
  app.add_flag("-q,--quiet", quiet, "Only warnings and errors; no progress bars");
  app.add_flag("-v,--verbose", verbose, "More logging (-vv for trace)");
  app.parse_complete_callback([&] { vitrine::ConfigureLogging(quiet ? -1 : verbose); });

  vitrine::app::RegisterDemoCommand(app);
  vitrine::app::RegisterCalibrateCommands(app);
  vitrine::app::RegisterSynthCommand(app);
  vitrine::app::RegisterCloudCommands(app);
  vitrine::app::RegisterDetectCommands(app);
  vitrine::app::RegisterSurveyCommands(app);
  vitrine::app::RegisterEvalStereoCommand(app);
  vitrine::app::RegisterStereoCommands(app);
  vitrine::app::RegisterTwinCommands(app);
  vitrine::app::RegisterRenderCommand(app);
  // Other areas add their Register*Command(s) call here.

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const vitrine::InputError& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const vitrine::OptionsError& e) {
    spdlog::error("{}", e.what());
    return 3;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}
