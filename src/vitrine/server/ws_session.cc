#include "vitrine/server/ws_session.h"

#include <boost/asio/bind_executor.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>

#include "vitrine/core/error.h"

namespace vitrine::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;

void WsOptions::Check() const {
  ProblemList problems("websocket options");
  problems.Require(std::isfinite(ping_interval_s) && ping_interval_s >= 0.05 && ping_interval_s <= 3600,
                   "ping_interval_s must be in [0.05, 3600] seconds");
  problems.Require(max_message_bytes >= 16, "max_message_bytes must be at least 16");
  for (const std::string& o : allowed_origins) problems.Require(!o.empty(), "allowed_origins has an empty entry");
  problems.ThrowIfAny();
}

namespace {

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return std::tolower(c); });
  return out;
}

std::string_view QueryOf(std::string_view target) {
  const auto q = target.find('?');
  return q == std::string_view::npos ? std::string_view() : target.substr(q + 1);
}

std::string_view PathOf(std::string_view target) { return target.substr(0, target.find('?')); }

std::string ErrorJson(std::string_view error, std::string_view field) {
  nlohmann::json j;
  j["error"] = std::string(error);
  j["field"] = std::string(field);
  return j.dump();
}

constexpr size_t kMaxControlQueue = 16;  // pongs/snapshots owed to a client that sends faster than it reads

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(beast::tcp_stream stream, std::shared_ptr<StreamHub> hub, WsOptions options)
      : ws_(OnStrand(std::move(stream))), hub_(std::move(hub)), options_(std::move(options)) {}

  void Start(http::request<http::string_body> request) {
    request_ = std::move(request);
    // Everything runs on the stream's strand, whatever executor the listener used.
    net::dispatch(ws_.get_executor(), [self = shared_from_this()] { self->Upgrade(); });
  }

 private:
  // The same connection on a strand of its executor, so completions never run concurrently even when
  // the listener's io_context has several threads.
  static beast::tcp_stream OnStrand(beast::tcp_stream stream) {
    net::ip::tcp::socket& old = stream.socket();
    auto strand = net::make_strand(old.get_executor());
    const auto protocol = old.local_endpoint().protocol();
    net::ip::tcp::socket socket(strand, protocol, old.release());
    return beast::tcp_stream(std::move(socket));
  }

  void Upgrade() {
    const std::string_view target(request_.target().data(), request_.target().size());
    if (PathOf(target) != "/ws") return Refuse(http::status::not_found, "no such stream", "target");
    try {
      since_ = ParseSinceParameter(target);
    } catch (const InputError& e) {
      return Refuse(http::status::bad_request, e.what(), "since");
    }
    const auto origin = request_[http::field::origin];
    const auto host = request_[http::field::host];
    if (!OriginAllowed(std::string_view(origin.data(), origin.size()), std::string_view(host.data(), host.size()),
                       options_.allowed_origins))
      return Refuse(http::status::forbidden, "origin not allowed", "Origin");

    beast::get_lowest_layer(ws_).expires_never();  // the websocket stream has its own timeouts
    websocket::stream_base::timeout timeouts;
    timeouts.handshake_timeout = std::chrono::seconds(10);
    // Beast pings after half the idle timeout and closes when nothing came back by the full timeout.
    timeouts.idle_timeout = std::chrono::milliseconds(static_cast<int64_t>(options_.ping_interval_s * 2000));
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.read_message_max(options_.max_message_bytes);
    ws_.auto_fragment(false);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "vitrine"); }));
    ws_.async_accept(request_, [self = shared_from_this()](beast::error_code ec) { self->OnAccept(ec); });
  }

  void Refuse(http::status status, std::string_view error, std::string_view field) {
    auto res = std::make_shared<http::response<http::string_body>>(status, request_.version());
    res->set(http::field::server, "vitrine");
    res->set(http::field::content_type, "application/json");
    res->keep_alive(false);
    res->body() = ErrorJson(error, field);
    res->prepare_payload();
    auto& stream = beast::get_lowest_layer(ws_);
    stream.expires_after(std::chrono::seconds(10));
    http::async_write(stream, *res,
                      [self = shared_from_this(), res](beast::error_code, size_t) {
                        beast::error_code ignored;
                        beast::get_lowest_layer(self->ws_).socket().shutdown(net::ip::tcp::socket::shutdown_send,
                                                                              ignored);
                      });
  }

  void OnAccept(beast::error_code ec) {
    if (ec) return;
    Subscribe(since_);
    Read();
  }

  void Subscribe(std::optional<uint64_t> since) {
    std::weak_ptr<Session> weak = weak_from_this();
    subscription_ = hub_->Subscribe(since, [weak, executor = ws_.get_executor()] {
      // Publisher's thread: only post, never touch the socket, and never hold the session here (the
      // last reference dropped on this thread would destroy it inside the hub's callback).
      net::post(executor, [weak] {
        if (auto self = weak.lock()) self->Send();
      });
    });
    Send();
  }

  void Read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
                     self->OnRead(ec);
                   });
  }

  void OnRead(beast::error_code ec) {
    if (ec) return Stop();  // closed by the peer, timed out, or too big (Beast has sent 1009)
    if (!ws_.got_text()) return CloseWith(websocket::close_code::policy_error, "binary messages are not accepted");
    const std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    ClientMessage message;
    try {
      message = ParseClientMessage(text);
    } catch (const InputError& e) {
      return CloseWith(websocket::close_code::policy_error, e.what());
    }
    if (control_.size() >= kMaxControlQueue)
      return CloseWith(websocket::close_code::policy_error, "too many requests before reading the answers");
    switch (message.type) {
      case ClientMessage::Type::kPing:
        control_.push_back(std::make_shared<const std::string>("{\"type\":\"pong\",\"seq\":" +
                                                               std::to_string(hub_->sequence()) + "}"));
        break;
      case ClientMessage::Type::kResync:
        if (subscription_) subscription_->Close();
        subscription_.reset();
        Subscribe(std::nullopt);
        break;
    }
    Send();
    Read();
  }

  void Send() {
    if (writing_ || stopped_) return;
    std::shared_ptr<const std::string> next;
    if (!control_.empty()) {
      next = std::move(control_.front());
      control_.pop_front();
    } else if (subscription_) {
      auto taken = subscription_->Take();
      if (!taken) return;  // on_ready posts Send() when the hub has more
      next = std::move(*taken);
    } else {
      return;
    }
    writing_ = true;
    ws_.text(true);
    ws_.async_write(net::buffer(*next), [self = shared_from_this(), next](
                                                                        beast::error_code ec, size_t) {
                      self->writing_ = false;
                      if (ec) return self->Stop();
                      self->Send();
                    });
  }

  void CloseWith(websocket::close_code code, std::string_view reason) {
    if (stopped_) return;
    Stop();
    // Close reasons are at most 123 bytes.
    const std::string_view text = reason.substr(0, 120);
    websocket::close_reason why(code, beast::string_view(text.data(), text.size()));
    ws_.async_close(why, [self = shared_from_this()](beast::error_code) {});
  }

  void Stop() {
    stopped_ = true;
    if (subscription_) subscription_->Close();
    subscription_.reset();
    control_.clear();
  }

  websocket::stream<beast::tcp_stream> ws_;
  std::shared_ptr<StreamHub> hub_;
  WsOptions options_;
  http::request<http::string_body> request_;
  std::optional<uint64_t> since_;
  std::unique_ptr<StreamSubscription> subscription_;
  std::deque<std::shared_ptr<const std::string>> control_;
  beast::flat_buffer buffer_;
  bool writing_ = false;
  bool stopped_ = false;
};

}  // namespace

void StartWebSocketSession(beast::tcp_stream stream, http::request<http::string_body> request,
                           std::shared_ptr<StreamHub> hub, WsOptions options) {
  options.Check();
  std::shared_ptr<Session> session;
  try {
    session = std::make_shared<Session>(std::move(stream), std::move(hub), std::move(options));
  } catch (const boost::system::system_error&) {
    return;  // the connection is already gone (moving it onto a strand failed): nothing to serve
  }
  session->Start(std::move(request));
}

std::optional<uint64_t> ParseSinceParameter(std::string_view target) {
  std::string_view query = QueryOf(target);
  std::optional<uint64_t> since;
  while (!query.empty()) {
    const auto amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    const auto eq = pair.find('=');
    if (pair.substr(0, eq) != "since") continue;
    if (since) throw InputError("since", "given more than once");
    const std::string_view value = eq == std::string_view::npos ? std::string_view() : pair.substr(eq + 1);
    if (value.empty()) throw InputError("since", "empty; expected a sequence number");
    if (value.size() > 20) throw InputError("since", "not a sequence number (too long)");
    uint64_t v = 0;
    for (char c : value) {
      if (c < '0' || c > '9') throw InputError("since", "not a decimal sequence number");
      const uint64_t digit = static_cast<uint64_t>(c - '0');
      if (v > (std::numeric_limits<uint64_t>::max() - digit) / 10)
        throw InputError("since", "sequence number out of range");
      v = v * 10 + digit;
    }
    since = v;
  }
  return since;
}

bool OriginAllowed(std::string_view origin, std::string_view host, const std::vector<std::string>& allowed) {
  const std::string o = Lower(origin);
  if (!allowed.empty()) {
    for (const std::string& a : allowed)
      if (a == "*" || Lower(a) == o) return true;
    return false;
  }
  if (o.empty()) return true;  // not a browser: no cross-site request to defend against
  std::string_view rest = o;
  if (rest.substr(0, 7) == "http://")
    rest.remove_prefix(7);
  else if (rest.substr(0, 8) == "https://")
    rest.remove_prefix(8);
  else
    return false;  // "null" (sandboxed/file pages) and other schemes
  if (rest.empty() || rest.find('/') != std::string_view::npos) return false;
  return !host.empty() && rest == Lower(host);
}

ClientMessage ParseClientMessage(std::string_view text) {
  const nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw InputError("websocket message", "not valid JSON");
  if (!j.is_object()) throw InputError("websocket message", "not a JSON object");
  const auto type = j.find("type");
  if (type == j.end()) throw InputError("websocket message", "field \"type\" is missing");
  if (!type->is_string()) throw InputError("websocket message", "field \"type\" is not a string");
  const std::string& t = type->get_ref<const std::string&>();
  ClientMessage m;
  if (t == "ping")
    m.type = ClientMessage::Type::kPing;
  else if (t == "resync")
    m.type = ClientMessage::Type::kResync;
  else
    throw InputError("websocket message", "field \"type\": unknown message type");
  return m;
}

}  // namespace vitrine::server
