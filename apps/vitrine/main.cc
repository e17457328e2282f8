// vitrine: stereo capture -> S-ELAS -> dense reconstruction -> digital twin.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <new>
#include <string>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/logging.h"
#include "vitrine/core/output_transaction.h"

namespace {

// CLI11 processes --help before it notices an unknown subcommand (and then prints the parent's help
// and exits 0): name the unknown command instead. Groups take no options before their subcommand.
std::string UnknownCommand(CLI::App& app, int argc, char** argv) {
  CLI::App* cur = &app;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--") break;
    if (a.empty() || a[0] == '-') continue;
    const auto subs = cur->get_subcommands({});
    if (subs.empty()) break;  // a leaf command: the rest are its own arguments
    CLI::App* next = nullptr;
    for (CLI::App* sub : subs) {
      if (sub->check_name(a)) next = sub;
    }
    if (!next) {
      const std::string path = cur == &app ? std::string("vitrine") : "vitrine " + cur->get_name();
      return fmt::format("'{}' is not a command of {} (see {} --help)", a, path, path);
    }
    cur = next;
  }
  return {};
}

}  // namespace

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
  vitrine::app::RegisterEvalTrajCommand(app);
  vitrine::app::RegisterServeCommand(app);
  vitrine::app::RegisterSlamCommand(app);
  // Other areas add their Register*Command(s) call here.

  if (const std::string unknown = UnknownCommand(app, argc, argv); !unknown.empty()) {
    std::fprintf(stderr, "%s\n", unknown.c_str());
    return 3;
  }
  // Exit codes (README): 0 success, 2 bad input, 3 bad options, 1 internal error (a bug).
  // Every output a command writes is staged and only renamed into place when the whole command
  // has succeeded, so a failing command leaves the files that existed before untouched.
  try {
    vitrine::OutputTransaction outputs;
    app.parse(argc, argv);
    outputs.Commit();
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help/version, or the error and a hint
    return code == 0 ? 0 : 3;
  } catch (const vitrine::InputError& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const vitrine::OptionsError& e) {
    spdlog::error("{}", e.what());
    return 3;
  } catch (const std::bad_alloc&) {
    spdlog::error("internal error: out of memory (an input or option that needs this much should have been refused)");
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return 1;
  }
  return 0;
}
