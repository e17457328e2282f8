#include "vitrine/server/serve.h"

#include <fmt/format.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "vitrine/core/error.h"
#include "vitrine/server/api.h"
#include "vitrine/server/api_json.h"
#include "vitrine/server/auth.h"
#include "vitrine/server/http_server.h"
#include "vitrine/server/store.h"
#include "vitrine/server/store_sink.h"
#include "vitrine/server/twin_stream.h"
#include "vitrine/twin/office_simulation.h"
#include "vitrine/twin/twin_run.h"

namespace vitrine::server {
namespace {

double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Paces a simulated twin to wall time: each batch waits until its simulated time has come (scaled by
// `speed`), then goes to the real sink. Stop() wakes it; the waiting Publish then throws Stopped, which
// unwinds the simulation loop.
class PacingSink final : public twin::TwinSink {
 public:
  struct Stopped {};
  PacingSink(twin::TwinSink& next, double speed) : next_(next), speed_(speed), start_(std::chrono::steady_clock::now()) {}
  void Publish(const std::vector<twin::TwinChange>& changes, double time) override {
    const auto due = start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                  std::chrono::duration<double>(time / speed_));
    std::unique_lock lock(mutex_);
    cv_.wait_until(lock, due, [&] { return stop_; });
    if (stop_) throw Stopped{};
    lock.unlock();
    next_.Publish(changes, time);
  }
  void Stop() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
  }

 private:
  twin::TwinSink& next_;
  double speed_;
  std::chrono::steady_clock::time_point start_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
};

}  // namespace

void ServeOptions::Check() const {
  ProblemList p("serve options");
  p.Require(!content.empty(), "--content is required");
  p.Require(port >= 0 && port <= 65535, "--port must be 0-65535");
  p.Require(threads >= 1 && threads <= 64, "--threads must be 1-64");
  p.Require(twin_source.empty() || twin_source == "synth" || !twin_plane_camera.empty() || !twin_mapping.empty(),
            "--twin-source other than synth needs --twin-plane-camera or --twin-mapping (how image points map to the floor)");
  p.Require(std::isfinite(twin_speed) && twin_speed > 0 && twin_speed <= 1000, "--twin-speed must be in (0, 1000]");
  p.Require(std::isfinite(max_upload_mb) && max_upload_mb >= 0.01 && max_upload_mb <= 4096, "--max-upload-mb must be 0.01-4096");
  p.ThrowIfAny();
}

void RunServer(const ServeOptions& options, const ServeCallbacks& callbacks) {
  options.Check();
  std::error_code ec;
  if (!std::filesystem::is_directory(options.content, ec)) {
    throw InputError(options.content.string(), "--content: not a folder");
  }
  const std::filesystem::path store_path = options.store.empty() ? options.content / "vitrine.db" : options.store;
  Store store(store_path);
  Auth auth(store);
  if (options.init_admin) {
    if (const auto password = auth.InitAdmin("admin")) {
      if (callbacks.on_admin_password) callbacks.on_admin_password("admin", *password);
    } else {
      spdlog::info("--init-admin: {} has users already; no new admin", store_path.string());
    }
  }
  store.DeleteExpiredTokens(UnixNow());

  ApiContext context;
  context.store = &store;
  context.auth = &auth;
  context.hub = std::make_shared<StreamHub>();
  context.metrics = std::make_shared<ServerMetrics>();
  const auto metrics = context.metrics;
  const auto groups = options.content / "survey" / "groups.yaml";
  if (std::filesystem::exists(groups, ec)) context.questionnaire = survey::ReadQuestionnaire(groups);
  const auto web = options.content / "web";
  if (std::filesystem::is_directory(web, ec)) context.web_root = web;
  // Everything the store knows about the twin is the stream's starting state.
  {
    std::vector<StreamUpdate> initial;
    for (const TwinObjectRow& o : store.ListTwinObjects()) initial.push_back({o.id, TwinObjectToJson(o), false});
    if (!initial.empty()) context.hub->Publish(std::move(initial));
  }
  const auto hub = context.hub;
  auto router = MakeApiRouter(std::move(context));

  HttpServerOptions http;
  http.host = options.host;
  http.port = options.port;
  http.threads = options.threads;
  http.metrics = metrics;
  http.max_upload_bytes = static_cast<size_t>(options.max_upload_mb * 1024 * 1024);

  // SIGINT/SIGTERM are taken by sigwait below: block them before any thread starts (threads inherit it).
  sigset_t signals, previous;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, &previous);
  struct RestoreMask {
    sigset_t mask;
    ~RestoreMask() { pthread_sigmask(SIG_SETMASK, &mask, nullptr); }
  } restore{previous};

  HttpServer server(http, router, hub);
  server.Start();

  std::unique_ptr<StoreSink> sink;
  std::unique_ptr<PacingSink> pacing;
  std::thread twin_thread;
  std::atomic<bool> stopping{false};
  if (!options.twin_source.empty() && options.twin_source != "synth") {
    // The full twin loop on a real source. Its options are checked here (a bad flag is refused before the
    // server reports ready); a source or model that fails once running is logged and the server goes on.
    sink = std::make_unique<StoreSink>(store, hub, options.twin_source, UnixNow());
    twin::TwinRunOptions run;
    run.source = options.twin_source;
    run.detector = "model";
    run.plane_camera = options.twin_plane_camera.string();
    run.mapping = options.twin_mapping.string();
    run.class_config = options.twin_class_config.string();
    // A live camera: the detector on its own thread, boxes tracked in between (video rate). Files are read
    // as fast as they are processed, so they detect on every frame (an unpaced file would end before
    // the first threaded result came back).
    run.schedule.async = options.twin_source.rfind("camera", 0) == 0;
    run.publish = sink.get();
    run.should_stop = [&stopping] { return stopping.load(); };
    run.Check();
    twin_thread = std::thread([run] {
      try {
        twin::RunTwin(run);
        spdlog::info("twin source {} ended", run.source);
      } catch (const std::exception& e) {
        spdlog::error("twin loop stopped: {}", e.what());
      }
    });
  } else if (options.twin_source == "synth") {
    sink = std::make_unique<StoreSink>(store, hub, "synth", UnixNow());
    pacing = std::make_unique<PacingSink>(*sink, options.twin_speed);
    twin_thread = std::thread([&pacing] {
      twin::OfficeSimulationOptions sim;
      sim.duration_s = 7 * 24 * 3600.0;
      sim.frame_interval_s = 0.5;
      try {
        twin::TwinState state;
        state.SetSink(pacing.get());
        twin::RunOfficeSimulation(sim, state);
      } catch (const PacingSink::Stopped&) {
      } catch (const std::exception& e) {
        spdlog::error("twin loop stopped: {}", e.what());
      }
    });
  }
  const std::string url = fmt::format("http://{}:{}/", options.host, server.port());
  if (callbacks.on_ready) callbacks.on_ready(url);

  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("signal {}: stopping", signal_number);
  if (pacing) pacing->Stop();
  stopping = true;
  if (twin_thread.joinable()) twin_thread.join();
  server.Stop();
}

}  // namespace vitrine::server
