#pragma once
// A WebSocket session bound to a StreamHub (a network header: include it only where connections are
// handled). After the upgrade the session sends the hub's snapshot (or a resume + deltas for
// /ws?since=SEQ), then every delta as it is published; it pings the client every ping_interval_s and
// closes a client that does not answer within two intervals; refuses an upgrade whose Origin is not
// allowed (HTTP 403 with a JSON error); closes with 1009 "message too big" when a client message
// exceeds max_message_bytes and with 1008 (policy) for a client message it does not understand.
// Writes are asynchronous and one at a time; a client that reads slowly only makes its own
// subscription coalesce, it never blocks the publisher or the other sessions.
//
// Client → server messages (JSON text): {"type":"ping"} → {"type":"pong","seq":N};
// {"type":"resync"} → a fresh snapshot. Anything else is a protocol error (close 1008).
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "vitrine/server/twin_stream.h"

namespace vitrine::server {

struct WsOptions {
  std::vector<std::string> allowed_origins;  // e.g. "http://localhost:8080"; empty = same host only
  double ping_interval_s = 15;
  size_t max_message_bytes = 64 << 10;  // largest message a client may send
  void Check() const;                   // throws OptionsError
};

// Takes over an HTTP connection whose request is a WebSocket upgrade to /ws[?since=SEQ] and serves it
// asynchronously on the stream's executor until it closes.
void StartWebSocketSession(boost::beast::tcp_stream stream,
                           boost::beast::http::request<boost::beast::http::string_body> request,
                           std::shared_ptr<StreamHub> hub, WsOptions options);

// --- pieces of the session, exposed for tests and the fuzz harness -------------------------------

// The ?since= of a /ws target: nullopt when absent; throws InputError (input "since") when present
// but not a decimal unsigned 64-bit number.
std::optional<uint64_t> ParseSinceParameter(std::string_view target);

// Whether an upgrade with this Origin header (empty = none sent) to this Host header is allowed.
// With no allowed_origins, a missing Origin (non-browser client) or one whose host[:port] equals Host.
bool OriginAllowed(std::string_view origin, std::string_view host, const std::vector<std::string>& allowed);

// A parsed client message.
struct ClientMessage {
  enum class Type { kPing, kResync };
  Type type = Type::kPing;
};
// Parses one client message; throws InputError (input "websocket message") naming the problem.
ClientMessage ParseClientMessage(std::string_view text);

}  // namespace vitrine::server
