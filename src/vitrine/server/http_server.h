#pragma once
// The HTTP listener (a network header: include it only where the server is assembled). Asynchronous
// Beast sessions on an io_context run by a few threads: requests are parsed with header and body size
// limits (413 JSON errors before the body is read when Content-Length is too large), routed through a
// Router, and answered with keep-alive; a WebSocket upgrade to /ws is handed to StartWebSocketSession.
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "vitrine/server/metrics.h"
#include "vitrine/server/router.h"
#include "vitrine/server/twin_stream.h"
#include "vitrine/server/ws_session.h"

namespace vitrine::server {

struct HttpServerOptions {
  std::string host = "127.0.0.1";
  int port = 0;  // 0: an ephemeral port (see HttpServer::port())
  int threads = 2;
  size_t max_header_bytes = 16 << 10;
  size_t max_body_bytes = 1 << 20;      // JSON bodies
  size_t max_upload_bytes = 256 << 20;  // bodies of the upload route (POST upload_path)
  std::string upload_path = "/api/v1/assets";
  double request_timeout_s = 30;  // reading one request / writing one response
  WsOptions ws;
  std::shared_ptr<ServerMetrics> metrics;  // when set, every routed request is observed (GET /metrics)
  void Check() const;  // OptionsError naming --host, --port, --threads
};

class HttpServer {
 public:
  // `hub` may be null (then /ws answers 404).
  HttpServer(HttpServerOptions options, std::shared_ptr<const Router> router, std::shared_ptr<StreamHub> hub);
  ~HttpServer();  // Stop()
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds and starts the threads; throws InputError naming "host:port" when the address cannot be bound.
  void Start();
  // Stops accepting, closes every connection and joins the threads (idempotent).
  void Stop();
  int port() const { return port_; }
  const HttpServerOptions& options() const { return options_; }

  struct Impl;

 private:
  HttpServerOptions options_;
  std::shared_ptr<const Router> router_;
  std::shared_ptr<StreamHub> hub_;
  std::unique_ptr<Impl> impl_;
  std::vector<std::thread> threads_;
  int port_ = 0;
};

}  // namespace vitrine::server
