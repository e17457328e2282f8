#pragma once
// `vitrine serve`: the store, the API, the web root and the live twin stream in one process, until
// SIGINT/SIGTERM. The small facade the CLI includes (no network headers).
#include <filesystem>
#include <functional>
#include <string>

namespace vitrine::server {

struct ServeOptions {
  std::filesystem::path content;  // --content DIR: DIR/web is the web root, DIR/survey/groups.yaml the questionnaire
  std::filesystem::path store;    // --store FILE (default DIR/vitrine.db)
  std::string host = "127.0.0.1";
  int port = 8080;
  int threads = 2;
  bool init_admin = false;  // --init-admin: on a new store, create "admin" and print its one-time password
  // --twin-source: "" (none) | synth (the simulated office, cheap: no rendering) | a video file | camera[:N] |
  // an image folder or glob: the full twin loop (detector, tracker, floor mapping) in a thread.
  std::string twin_source;
  std::filesystem::path twin_plane_camera;  // --twin-plane-camera: the camera w.r.t. the floor (JSON)
  std::filesystem::path twin_mapping;       // --twin-mapping: a fitted image->floor mapping model (JSON)
  std::filesystem::path twin_class_config;  // --twin-class-config (default: the shipped classes and thresholds)
  double twin_speed = 1.0;  // --twin-speed: simulated seconds per wall second (synth)
  double max_upload_mb = 256;
  void Check() const;  // OptionsError naming the flag
};

struct ServeCallbacks {
  std::function<void(const std::string& url)> on_ready;  // once /api/v1/health answers
  // --init-admin on a new store: the admin's name and one-time password (shown once, never stored).
  std::function<void(const std::string& name, const std::string& password)> on_admin_password;
};

// Runs the server until SIGINT or SIGTERM. Throws InputError / OptionsError for bad content, store or
// address (naming the flag or file).
void RunServer(const ServeOptions& options, const ServeCallbacks& callbacks = {});

}  // namespace vitrine::server
