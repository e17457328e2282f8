#pragma once
// Test helpers (header-only, included by *_test.cc only): a real server on 127.0.0.1 with an
// ephemeral port over a fresh store, and a blocking Beast client.
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <map>
#include <memory>
#include <string>

#include "vitrine/server/api.h"
#include "vitrine/server/http_server.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::server::testing {

struct Reply {
  int status = 0;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string Header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? "" : it->second;
  }
};

// One request on a fresh connection (the target is sent exactly as given).
inline Reply Fetch(int port, const std::string& method, const std::string& target, const std::string& body = "",
                   const std::map<std::string, std::string>& headers = {}) {
  namespace beast = boost::beast;
  namespace http = beast::http;
  boost::asio::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.expires_after(std::chrono::seconds(30));
  stream.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::string_body> req{http::string_to_verb(method), target, 11};
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  for (const auto& [k, v] : headers) req.set(k, v);
  if (!body.empty() || method == "POST" || method == "PUT") {
    req.body() = body;
    req.prepare_payload();
  }
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(1ull << 30);
  if (method == "HEAD") parser.skip(true);
  http::read(stream, buffer, parser);
  Reply r;
  r.status = static_cast<int>(parser.get().result_int());
  for (const auto& f : parser.get()) {
    std::string name(f.name_string());
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    r.headers[name] = std::string(f.value());
  }
  r.body = parser.get().body();
  beast::error_code ec;
  stream.socket().shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
  return r;
}

// Raw bytes in, raw bytes out (until the server closes or 64 KiB), for malformed requests.
inline std::string RawExchange(int port, const std::string& bytes) {
  namespace beast = boost::beast;
  boost::asio::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.expires_after(std::chrono::seconds(30));
  stream.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  boost::asio::write(stream, boost::asio::buffer(bytes));
  std::string out;
  char buf[4096];
  for (;;) {
    beast::error_code ec;
    const size_t n = stream.read_some(boost::asio::buffer(buf), ec);
    out.append(buf, n);
    if (ec || out.size() > (64 << 10)) break;
  }
  return out;
}

// Store + auth + hub + API + HTTP server, stopped and removed on destruction.
class TestServer {
 public:
  explicit TestServer(HttpServerOptions options = {}, std::filesystem::path web_root = {})
      : store_(dir_ / "store.db") {
    AuthOptions ao;
    ao.cost = PasswordCost::Minimum();
    ao.max_failures = 3;
    auth_ = std::make_unique<Auth>(store_, ao);
    hub_ = std::make_shared<StreamHub>();
    ApiContext c;
    c.store = &store_;
    c.auth = auth_.get();
    c.hub = hub_;
    c.web_root = std::move(web_root);
    metrics_ = std::make_shared<ServerMetrics>();
    c.metrics = metrics_;
    router_ = MakeApiRouter(c);
    options.metrics = metrics_;
    options.host = "127.0.0.1";
    options.port = 0;
    server_ = std::make_unique<HttpServer>(options, router_, hub_);
    server_->Start();
  }
  ~TestServer() { server_->Stop(); }

  int port() const { return server_->port(); }
  Store& store() { return store_; }
  Auth& auth() { return *auth_; }
  StreamHub& hub() { return *hub_; }
  const Router& router() const { return *router_; }
  const vitrine::testing::TempDir& dir() const { return dir_; }

  // A bearer header for a new user of `role` (or a visit token for the visitor role).
  std::map<std::string, std::string> Bearer(Role role) {
    std::string token;
    if (role == Role::kVisitor) {
      token = auth_->CreateVisit(Now()).token;
    } else {
      const std::string name = std::string(RoleName(role)) + std::to_string(++users_);
      auth_->CreateUser(name, "a long enough password", role);
      token = auth_->Login(name, "a long enough password", "test", Now()).token;
    }
    return {{"Authorization", "Bearer " + token}};
  }
  static double Now() {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  }

 private:
  vitrine::testing::TempDir dir_;
  Store store_;
  std::unique_ptr<Auth> auth_;
  std::shared_ptr<StreamHub> hub_;
  std::shared_ptr<ServerMetrics> metrics_;
  std::shared_ptr<Router> router_;
  std::unique_ptr<HttpServer> server_;
  int users_ = 0;
};

}  // namespace vitrine::server::testing
