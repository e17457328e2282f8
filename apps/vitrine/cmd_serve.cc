// vitrine serve: the museum + twin server (store, REST API, web root, live twin stream).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cstdio>

#include "commands.h"
#include "vitrine/server/serve.h"

namespace vitrine::app {

void RegisterServeCommand(CLI::App& app) {
  auto options = std::make_shared<server::ServeOptions>();
  auto content = std::make_shared<std::string>();
  auto store = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "serve", "Serve a museum and its twin: SQLite store, REST API under /api/v1/, WebSocket /ws, the web root");
  cmd->add_option("--content", *content, "Content folder: web/ is served as the web root, survey/groups.yaml is the "
                                         "questionnaire; the store defaults to vitrine.db in it")
      ->required();
  cmd->add_option("--store", *store, "SQLite store file (created when missing; default CONTENT/vitrine.db)");
  cmd->add_option("--host", options->host, "Address to listen on")->capture_default_str();
  cmd->add_option("--port", options->port, "TCP port (0: any free port, printed)")->capture_default_str();
  cmd->add_option("--threads", options->threads, "Network threads")->capture_default_str();
  cmd->add_flag("--init-admin", options->init_admin,
                "On a new store: create the user 'admin' and print its one-time password");
  cmd->add_option("--twin-source", options->twin_source,
                  "Run a twin inside the server: synth (the simulated office), a video file, camera[:N] or images");
  cmd->add_option("--twin-plane-camera", options->twin_plane_camera, "Twin camera w.r.t. the floor (JSON; not for synth)");
  cmd->add_option("--twin-mapping", options->twin_mapping, "Twin image->floor mapping model (JSON; not for synth)");
  cmd->add_option("--twin-class-config", options->twin_class_config, "Twin classes, mobility, thresholds (YAML/JSON)");
  cmd->add_option("--twin-speed", options->twin_speed, "Simulated seconds per second (synth)")->capture_default_str();
  cmd->add_option("--max-upload-mb", options->max_upload_mb, "Largest asset upload (MiB)")->capture_default_str();
  cmd->callback([options, content, store] {
    options->content = *content;
    options->store = *store;
    server::ServeCallbacks callbacks;
    callbacks.on_admin_password = [](const std::string& name, const std::string& password) {
      std::printf("admin user '%s', one-time password (shown once, change it): %s\n", name.c_str(), password.c_str());
      std::fflush(stdout);
    };
    callbacks.on_ready = [](const std::string& url) {
      std::printf("serving %s (Ctrl-C stops)\n", url.c_str());
      std::fflush(stdout);
    };
    server::RunServer(*options, callbacks);
  });
}

}  // namespace vitrine::app
