#include "vitrine/server/http_server.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket/rfc6455.hpp>
#include <cctype>
#include <chrono>
#include <cmath>
#include <optional>

namespace vitrine::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct Shared {
  HttpServerOptions options;
  std::shared_ptr<const Router> router;
  std::shared_ptr<StreamHub> hub;
};

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket&& socket, const Shared& shared) : stream_(std::move(socket)), shared_(shared) {}

  void Run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&Session::ReadHeader, shared_from_this()));
  }

 private:
  void ReadHeader() {
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(shared_.options.max_header_bytes));
    parser_->body_limit(shared_.options.max_body_bytes);
    stream_.expires_after(Seconds(shared_.options.request_timeout_s));
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&Session::OnHeader, shared_from_this()));
  }

  // A read error: a malformed request gets a JSON error (and the connection closes); a closed or timed-out
  // connection is just closed.
  void OnReadError(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == net::error::eof || ec == beast::error::timeout ||
        ec == net::error::operation_aborted || ec == net::error::connection_reset) {
      return Close();
    }
    if (ec == http::error::body_limit) {
      return SendError(413, fmt::format("request body over the limit of {} bytes", limit_), "body");
    }
    if (ec == http::error::header_limit) {
      return SendError(431, fmt::format("request headers over the limit of {} bytes", shared_.options.max_header_bytes),
                       "headers");
    }
    if (ec.category() == beast::http::make_error_code(http::error::bad_method).category()) {
      return SendError(400, "malformed HTTP request: " + ec.message(), "request");
    }
    Close();
  }

  void OnHeader(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    auto& req = parser_->get();
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    if (beast::websocket::is_upgrade(req)) {
      if (path == "/ws" && shared_.hub) {
        stream_.expires_never();
        StartWebSocketSession(std::move(stream_), parser_->release(), shared_.hub, shared_.options.ws);
        return;
      }
      return SendError(404, "no WebSocket endpoint at " + path, "path");
    }
    const bool upload = req.method() == http::verb::post && path == shared_.options.upload_path;
    limit_ = upload ? shared_.options.max_upload_bytes : shared_.options.max_body_bytes;
    if (const auto length = parser_->content_length(); length && *length > limit_) {
      return SendError(413, fmt::format("request body of {} bytes over the limit of {} bytes", *length, limit_), "body");
    }
    parser_->body_limit(limit_);
    if (parser_->is_done()) return Handle();
    if (Lower(std::string(req[http::field::expect])) == "100-continue") {
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, req.version());
      http::async_write(stream_, *cont, [self = shared_from_this(), cont](beast::error_code ec, std::size_t) {
        if (ec) return self->Close();
        self->ReadBody();
      });
      return;
    }
    ReadBody();
  }

  void ReadBody() {
    stream_.expires_after(Seconds(shared_.options.request_timeout_s));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&Session::OnBody, shared_from_this()));
  }

  void OnBody(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    Handle();
  }

  void Handle() {
    http::request<http::string_body> req = parser_->release();
    HttpRequest request;
    request.method = std::string(req.method_string());
    request.target = std::string(req.target());
    for (const auto& field : req) request.headers[Lower(std::string(field.name_string()))] = std::string(field.value());
    request.body = std::move(req.body());
    beast::error_code ec;
    const auto remote = stream_.socket().remote_endpoint(ec);
    request.remote = ec ? std::string() : remote.address().to_string();
    HttpResponse response;
    const auto started = std::chrono::steady_clock::now();
    try {
      ParseTarget(request.target, request.path, request.query);
      response = shared_.router->Dispatch(request);
    } catch (const HttpError& e) {
      response = ErrorResponse(e.status(), e.what(), e.field());
    }
    if (shared_.options.metrics)
      shared_.options.metrics->ObserveRequest(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), response.status);
    Send(std::move(response), req.version(), req.keep_alive(), req.method() == http::verb::head);
  }

  void SendError(int status, const std::string& message, const std::string& field) {
    Send(ErrorResponse(status, message, field), 11, /*keep_alive=*/false, /*head=*/false);
  }

  template <typename Message>
  void Prepare(Message& res, const HttpResponse& response, bool keep_alive) {
    res.set(http::field::server, "vitrine");
    if (!response.content_type.empty()) res.set(http::field::content_type, response.content_type);
    for (const auto& [name, value] : response.headers) res.insert(name, value);
    res.keep_alive(keep_alive);
  }

  void Send(HttpResponse response, unsigned version, bool keep_alive, bool head) {
    const auto status = static_cast<http::status>(response.status);
    if (!response.file.empty() && !head) {
      http::file_body::value_type body;
      beast::error_code ec;
      body.open(response.file.c_str(), beast::file_mode::scan, ec);
      if (ec) {
        spdlog::warn("cannot open {}: {}", response.file.string(), ec.message());
        return Send(ErrorResponse(404, "the file is gone", "path"), version, keep_alive, head);
      }
      auto res = std::make_shared<http::response<http::file_body>>(std::piecewise_construct, std::make_tuple(std::move(body)),
                                                                    std::make_tuple(status, version));
      Prepare(*res, response, keep_alive);
      res->prepare_payload();
      return Write(res);
    }
    auto res = std::make_shared<http::response<http::string_body>>(status, version);
    Prepare(*res, response, keep_alive);
    if (head) {
      res->content_length(response.file.empty() ? response.body.size() : response.file_size);
    } else if (response.status != 204 && response.status != 304) {
      res->body() = std::move(response.body);
      res->prepare_payload();
    }
    Write(res);
  }

  template <typename Message>
  void Write(std::shared_ptr<Message> res) {
    stream_.expires_after(Seconds(shared_.options.request_timeout_s));
    const bool close = !res->keep_alive();
    http::async_write(stream_, *res, [self = shared_from_this(), res, close](beast::error_code ec, std::size_t) {
      if (ec || close) return self->Close();
      self->ReadHeader();
    });
  }

  void Close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  size_t limit_ = 0;
  const Shared& shared_;
};

}  // namespace

void HttpServerOptions::Check() const {
  ProblemList p("server options");
  p.Require(!host.empty(), "--host must not be empty");
  p.Require(port >= 0 && port <= 65535, "--port must be 0-65535");
  p.Require(threads >= 1 && threads <= 64, "--threads must be 1-64");
  p.Require(max_header_bytes >= 1024, "header limit must be >= 1 KiB");
  p.Require(max_body_bytes >= 1024, "body limit must be >= 1 KiB");
  p.Require(max_upload_bytes >= 1024, "--max-upload must be >= 1 KiB");
  p.Require(request_timeout_s > 0 && std::isfinite(request_timeout_s), "request timeout must be > 0 s");
  p.ThrowIfAny();
  ws.Check();
}

struct HttpServer::Impl {
  Shared shared;
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::atomic<bool> stopped{false};

  void Accept() {
    acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (!acceptor.is_open()) return;
        spdlog::debug("accept: {}", ec.message());
      } else {
        std::make_shared<Session>(std::move(socket), shared)->Run();
      }
      Accept();
    });
  }
};

HttpServer::HttpServer(HttpServerOptions options, std::shared_ptr<const Router> router, std::shared_ptr<StreamHub> hub)
    : options_(std::move(options)), router_(std::move(router)), hub_(std::move(hub)) {
  options_.Check();
  if (!router_) throw OptionsError("the HTTP server needs a router");
}

HttpServer::~HttpServer() { Stop(); }

void HttpServer::Start() {
  if (impl_) return;
  impl_ = std::make_unique<Impl>();
  impl_->shared = {options_, router_, hub_};
  const std::string where = fmt::format("{}:{}", options_.host, options_.port);
  beast::error_code ec;
  tcp::resolver resolver(impl_->ioc);
  const auto endpoints = resolver.resolve(options_.host, std::to_string(options_.port), ec);
  if (ec || endpoints.empty()) throw InputError(where, "cannot resolve the host (--host): " + ec.message());
  const tcp::endpoint endpoint = endpoints.begin()->endpoint();
  auto& acceptor = impl_->acceptor;
  acceptor.open(endpoint.protocol(), ec);
  if (!ec) acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(endpoint, ec);
  if (!ec) acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    impl_.reset();
    throw InputError(where, "cannot listen there (--host/--port): " + ec.message());
  }
  port_ = acceptor.local_endpoint().port();
  impl_->Accept();
  for (int i = 0; i < options_.threads; ++i) {
    threads_.emplace_back([impl = impl_.get()] {
      for (;;) {
        try {
          impl->ioc.run();
          return;
        } catch (const std::exception& e) {
          spdlog::error("server thread: {}", e.what());
        }
      }
    });
  }
}

void HttpServer::Stop() {
  if (!impl_) return;
  net::post(impl_->ioc, [impl = impl_.get()] {
    beast::error_code ec;
    impl->acceptor.close(ec);
  });
  impl_->ioc.stop();
  for (std::thread& t : threads_) t.join();
  threads_.clear();
  impl_.reset();  // destroys the pending handlers, and with them the sessions and their sockets
}

}  // namespace vitrine::server
