#include "vitrine/server/ws_session.h"

#include <gtest/gtest.h>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <map>
#include <random>
#include <thread>

#include "vitrine/core/error.h"

namespace vitrine::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using namespace std::chrono_literals;

// The smallest listener that hands WebSocket upgrades to StartWebSocketSession (the real HTTP server is
// http_server.h); runs one io_context thread, stopped by the destructor.
class TestListener {
 public:
  TestListener(std::shared_ptr<StreamHub> hub, WsOptions options, int send_buffer = 0)
      : hub_(std::move(hub)), options_(std::move(options)), send_buffer_(send_buffer) {
    acceptor_.open(tcp::v4());
    acceptor_.set_option(net::socket_base::reuse_address(true));
    acceptor_.bind({net::ip::make_address("127.0.0.1"), 0});
    acceptor_.listen();
    port_ = acceptor_.local_endpoint().port();
    Accept();
    thread_ = std::thread([this] { ioc_.run(); });
  }
  ~TestListener() {
    ioc_.stop();
    thread_.join();
  }
  unsigned short port() const { return port_; }

 private:
  struct Pending {
    explicit Pending(tcp::socket s) : stream(std::move(s)) {}
    beast::tcp_stream stream;
    beast::flat_buffer buffer;
    http::request<http::string_body> request;
  };

  void Accept() {
    acceptor_.async_accept(net::make_strand(ioc_), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) return;
      if (send_buffer_ > 0) socket.set_option(net::socket_base::send_buffer_size(send_buffer_));
      auto pending = std::make_shared<Pending>(std::move(socket));
      pending->stream.expires_after(10s);
      http::async_read(pending->stream, pending->buffer, pending->request,
                       [this, pending](beast::error_code ec, size_t) {
                         if (ec || !websocket::is_upgrade(pending->request)) return;
                         StartWebSocketSession(std::move(pending->stream), std::move(pending->request), hub_,
                                               options_);
                       });
      Accept();
    });
  }

  std::shared_ptr<StreamHub> hub_;
  WsOptions options_;
  int send_buffer_;
  net::io_context ioc_;
  tcp::acceptor acceptor_{ioc_};
  unsigned short port_ = 0;
  std::thread thread_;
};

// A real Beast client on its own io_context; every operation is bounded in time (a failed test must
// not hang): it runs the io_context until the operation completes or the deadline passes.
class TestClient {
 public:
  struct Connected {
    beast::error_code ec;
    int status = 0;
    std::string body;
  };

  Connected Connect(unsigned short port, const std::string& target, const std::string& origin = "",
                    int receive_buffer = 0) {
    auto& sock = beast::get_lowest_layer(ws_).socket();
    sock.open(tcp::v4());
    if (receive_buffer > 0) sock.set_option(net::socket_base::receive_buffer_size(receive_buffer));
    Connected out;
    bool done = false;
    sock.async_connect({net::ip::make_address("127.0.0.1"), port}, [&](beast::error_code ec) {
      out.ec = ec;
      done = true;
    });
    Run(done, 5s);
    if (!done || out.ec) return out;
    host_ = "127.0.0.1:" + std::to_string(port);
    if (!origin.empty())
      ws_.set_option(websocket::stream_base::decorator(
          [origin](websocket::request_type& req) { req.set(http::field::origin, origin); }));
    done = false;
    ws_.async_handshake(response_, host_, target, [&](beast::error_code ec) {
      out.ec = ec;
      done = true;
    });
    Run(done, 5s);
    if (!done) out.ec = net::error::timed_out;
    out.status = static_cast<int>(response_.result_int());
    out.body = response_.body();
    return out;
  }

  // The next message, or nullopt with `error` set (closed, timed out).
  std::optional<std::string> Read(std::chrono::milliseconds timeout = 5000ms) {
    bool done = false;
    beast::error_code ec;
    buffer_.consume(buffer_.size());
    ws_.async_read(buffer_, [&](beast::error_code e, size_t) {
      ec = e;
      done = true;
    });
    Run(done, timeout);
    if (!done) {
      beast::get_lowest_layer(ws_).cancel();
      Run(done, 1000ms);
      error = net::error::timed_out;
      return std::nullopt;
    }
    error = ec;
    if (ec) return std::nullopt;
    return beast::buffers_to_string(buffer_.data());
  }

  beast::error_code Write(const std::string& text) {
    bool done = false;
    beast::error_code ec;
    ws_.text(true);
    ws_.async_write(net::buffer(text), [&](beast::error_code e, size_t) {
      ec = e;
      done = true;
    });
    Run(done, 5s);
    return done ? ec : net::error::timed_out;
  }

  void Close() {
    bool done = false;
    ws_.async_close(websocket::close_code::normal, [&](beast::error_code) { done = true; });
    Run(done, 2s);
  }

  websocket::stream<beast::tcp_stream>& ws() { return ws_; }
  beast::error_code error;

 private:
  void Run(bool& done, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    ioc_.restart();
    while (!done && std::chrono::steady_clock::now() < deadline) ioc_.run_one_until(deadline);
  }

  net::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_{ioc_};
  beast::flat_buffer buffer_;
  websocket::response_type response_;
  std::string host_;
};

// What a browser keeps: the objects at a sequence number, from snapshot/resume/deltas.
struct View {
  uint64_t seq = 0;
  std::map<std::string, json> objects;
  int snapshots = 0, deltas = 0, coalesced = 0, resumes = 0;

  void Apply(const std::string& text) {
    const json m = json::parse(text);
    const std::string type = m.at("type");
    if (type == "snapshot") {
      objects.clear();
      for (const auto& [id, state] : m.at("objects").items()) objects[id] = state;
      seq = m.at("seq");
      ++snapshots;
    } else if (type == "resume") {
      EXPECT_EQ(m.at("since").get<uint64_t>(), seq);
      ++resumes;
    } else if (type == "delta") {
      EXPECT_EQ(m.at("base").get<uint64_t>(), seq) << text.substr(0, 200);
      if (m.contains("coalesced"))
        ++coalesced;
      else
        EXPECT_EQ(m.at("seq").get<uint64_t>(), seq + 1);
      for (const auto& u : m.at("updates")) {
        if (u.contains("removed"))
          objects.erase(u.at("id").get<std::string>());
        else
          objects[u.at("id").get<std::string>()] = u.at("state");
      }
      seq = m.at("seq");
      ++deltas;
    } else if (type != "pong") {
      ADD_FAILURE() << "unexpected message " << text.substr(0, 200);
    }
  }
  // Reads until the view reaches `target` (false on a read error or time-out).
  bool ReadUntil(TestClient& client, uint64_t target) {
    while (seq < target) {
      auto m = client.Read();
      if (!m) return false;
      Apply(*m);
    }
    return true;
  }
};

std::map<std::string, json> SnapshotObjects(const StreamHub& hub) {
  std::map<std::string, json> out;
  const json snapshot = json::parse(hub.SnapshotJson());  // (kept alive: items() refers into it)
  for (const auto& [id, state] : snapshot.at("objects").items()) out[id] = state;
  return out;
}

std::vector<StreamUpdate> Frame(int tick, int objects, size_t padding = 0) {
  std::vector<StreamUpdate> batch;
  for (int i = 0; i < objects; ++i)
    batch.push_back({"twin/" + std::to_string(i),
                     "{\"x\":" + std::to_string(tick * 0.01 + i) + ",\"tick\":" + std::to_string(tick) +
                         ",\"pad\":\"" + std::string(padding, 'p') + "\"}",
                     false});
  return batch;
}

TEST(WsSession, SnapshotThenDeltasThenResumeAfterReconnect) {
  auto hub = std::make_shared<StreamHub>();
  hub->Publish(Frame(0, 3));
  TestListener listener(hub, WsOptions{});
  View view;
  {
    TestClient client;
    const auto c = client.Connect(listener.port(), "/ws");
    ASSERT_FALSE(c.ec) << c.ec.message();
    auto first = client.Read();
    ASSERT_TRUE(first) << client.error.message();
    view.Apply(*first);
    EXPECT_EQ(view.snapshots, 1);
    EXPECT_EQ(view.seq, 1u);
    for (int t = 1; t <= 5; ++t) hub->Publish(Frame(t, 3));
    ASSERT_TRUE(view.ReadUntil(client, 6));
    EXPECT_EQ(view.deltas, 5);
    // A client ping is answered with the current sequence.
    ASSERT_FALSE(client.Write(R"({"type":"ping"})"));
    auto pong = client.Read();
    ASSERT_TRUE(pong);
    EXPECT_EQ(json::parse(*pong), json::parse(R"({"type":"pong","seq":6})"));
    client.Close();
  }
  hub->Publish(Frame(6, 3));
  hub->Publish({{"twin/1", "", true}});
  TestClient again;
  ASSERT_FALSE(again.Connect(listener.port(), "/ws?since=" + std::to_string(view.seq)).ec);
  ASSERT_TRUE(view.ReadUntil(again, 8));
  EXPECT_EQ(view.resumes, 1);
  EXPECT_EQ(view.snapshots, 1);  // no second snapshot: the two missed deltas were replayed
  EXPECT_EQ(view.objects, SnapshotObjects(*hub));
  EXPECT_EQ(view.objects.count("twin/1"), 0u);
  // A resync asks for a fresh snapshot.
  ASSERT_FALSE(again.Write(R"({"type":"resync"})"));
  auto snap = again.Read();
  ASSERT_TRUE(snap);
  EXPECT_EQ(json::parse(*snap).at("type"), "snapshot");
}

TEST(WsSession, TooOldResumeGetsASnapshotAndBadSinceIsRefused) {
  StreamOptions so;
  so.history = 2;
  auto hub = std::make_shared<StreamHub>(so);
  for (int t = 0; t < 10; ++t) hub->Publish(Frame(t, 2));
  TestListener listener(hub, WsOptions{});
  for (const char* since : {"1", "999"}) {
    TestClient client;
    ASSERT_FALSE(client.Connect(listener.port(), std::string("/ws?since=") + since).ec);
    auto first = client.Read();
    ASSERT_TRUE(first);
    EXPECT_EQ(json::parse(*first).at("type"), "snapshot") << since;
    EXPECT_EQ(json::parse(*first).at("seq"), 10);
  }
  for (const char* target : {"/ws?since=abc", "/ws?since=-1", "/ws?since=99999999999999999999999"}) {
    TestClient client;
    const auto c = client.Connect(listener.port(), target);
    EXPECT_EQ(c.ec, websocket::error::upgrade_declined) << target;
    EXPECT_EQ(c.status, 400) << target;
    EXPECT_EQ(json::parse(c.body).at("field"), "since") << target;
  }
  TestClient other_path;
  EXPECT_EQ(other_path.Connect(listener.port(), "/wsx").status, 404);
}

TEST(WsSession, SlowClientIsCoalescedWhileOthersKeepUp) {
  StreamOptions so;
  so.client_buffer = 4;
  auto hub = std::make_shared<StreamHub>(so);
  hub->Publish(Frame(0, 200, 64));
  // Small socket buffers so that a client that does not read backs up within a few messages.
  TestListener listener(hub, WsOptions{}, /*send_buffer=*/4096);
  TestClient slow, fast;
  ASSERT_FALSE(slow.Connect(listener.port(), "/ws", "", /*receive_buffer=*/4096).ec);
  ASSERT_FALSE(fast.Connect(listener.port(), "/ws").ec);
  View slow_view, fast_view;
  auto s0 = slow.Read();
  ASSERT_TRUE(s0);
  slow_view.Apply(*s0);
  ASSERT_TRUE(fast_view.ReadUntil(fast, 1));
  ASSERT_EQ(fast_view.snapshots, 1);
  constexpr int kTicks = 120;  // ~24 KB each: far more than the slow client's socket buffers hold
  for (int t = 1; t <= kTicks; ++t) {
    hub->Publish(Frame(t, 200, 64));
    // The fast client gets every delta while the slow one reads nothing.
    ASSERT_TRUE(fast_view.ReadUntil(fast, hub->sequence())) << "tick " << t << ": " << fast.error.message();
  }
  EXPECT_EQ(fast_view.deltas, kTicks);
  EXPECT_EQ(fast_view.coalesced, 0);
  const auto c = hub->counters();
  EXPECT_GT(c.dropped, 0u);
  EXPECT_GT(c.coalesced, 0u);
  EXPECT_EQ(c.clients, 2u);
  // Now the slow client reads: it ends on the latest state with far fewer messages.
  ASSERT_TRUE(slow_view.ReadUntil(slow, hub->sequence())) << slow.error.message();
  EXPECT_GE(slow_view.coalesced, 1);
  EXPECT_LT(slow_view.deltas, kTicks);
  EXPECT_EQ(slow_view.objects, SnapshotObjects(*hub));
  EXPECT_EQ(fast_view.objects, SnapshotObjects(*hub));
}

TEST(WsSession, OriginIsChecked) {
  auto hub = std::make_shared<StreamHub>();
  {
    WsOptions options;
    options.allowed_origins = {"http://museum.example"};
    TestListener listener(hub, options);
    TestClient evil;
    const auto refused = evil.Connect(listener.port(), "/ws", "http://evil.example");
    EXPECT_EQ(refused.ec, websocket::error::upgrade_declined);
    EXPECT_EQ(refused.status, 403);
    EXPECT_EQ(json::parse(refused.body).at("field"), "Origin");
    TestClient good;
    EXPECT_FALSE(good.Connect(listener.port(), "/ws", "http://museum.example").ec);
  }
  TestListener same_host(hub, WsOptions{});
  TestClient same, cross, none;
  EXPECT_FALSE(same.Connect(same_host.port(), "/ws", "http://127.0.0.1:" + std::to_string(same_host.port())).ec);
  EXPECT_EQ(cross.Connect(same_host.port(), "/ws", "http://127.0.0.1:1").status, 403);
  EXPECT_FALSE(none.Connect(same_host.port(), "/ws").ec);  // no Origin: not a browser
}

TEST(WsSession, OversizedOrMalformedClientMessagesCloseTheConnection) {
  auto hub = std::make_shared<StreamHub>();
  WsOptions options;
  options.max_message_bytes = 1024;
  TestListener listener(hub, options);
  {
    TestClient client;
    ASSERT_FALSE(client.Connect(listener.port(), "/ws").ec);
    ASSERT_TRUE(client.Read());  // snapshot
    client.Write(std::string(2000, 'x'));
    EXPECT_FALSE(client.Read());
    // The close frame arrives; the rest of the oversized message is never read by the server, so the
    // teardown after it may end in a reset rather than a clean EOF.
    EXPECT_NE(client.error, net::error::timed_out);
    EXPECT_EQ(client.ws().reason().code, websocket::close_code::too_big) << client.error.message();
  }
  for (const char* bad : {R"({"type":"subscribe"})", "not json", "[1]", R"({"type":7})"}) {
    TestClient client;
    ASSERT_FALSE(client.Connect(listener.port(), "/ws").ec);
    ASSERT_TRUE(client.Read());
    ASSERT_FALSE(client.Write(bad));
    EXPECT_FALSE(client.Read());
    EXPECT_EQ(client.error, websocket::error::closed) << bad;
    EXPECT_EQ(client.ws().reason().code, websocket::close_code::policy_error) << bad;
  }
  // The server still serves after all that.
  TestClient after;
  ASSERT_FALSE(after.Connect(listener.port(), "/ws").ec);
  EXPECT_TRUE(after.Read());
}

TEST(WsSession, PingsClientsAndClosesOneThatDoesNotAnswer) {
  auto hub = std::make_shared<StreamHub>();
  WsOptions options;
  options.ping_interval_s = 0.1;
  TestListener listener(hub, options);
  TestClient reader;
  ASSERT_FALSE(reader.Connect(listener.port(), "/ws").ec);
  ASSERT_TRUE(reader.Read());
  int pings = 0;
  reader.ws().control_callback([&](websocket::frame_type kind, beast::string_view) {
    if (kind == websocket::frame_type::ping) ++pings;
  });
  // A reading client answers the pings (Beast does while a read is pending) and stays connected.
  hub->Publish(Frame(1, 1));
  ASSERT_TRUE(reader.Read());
  EXPECT_FALSE(reader.Read(800ms));  // nothing published: times out on our side...
  EXPECT_EQ(reader.error, net::error::timed_out);
  EXPECT_GE(pings, 1);  // ...but the server pinged meanwhile
  // A client that reads nothing for several intervals does not answer the pings and is closed.
  TestClient silent;
  ASSERT_FALSE(silent.Connect(listener.port(), "/ws").ec);
  ASSERT_TRUE(silent.Read());
  std::this_thread::sleep_for(1s);
  auto m = silent.Read(3000ms);
  EXPECT_FALSE(m);
  EXPECT_NE(silent.error, net::error::timed_out) << "the server should have closed the connection";
}

// Fuzz pass over the client message parser and the upgrade's query/origin parsing: mutations of valid
// inputs; the only failure allowed is InputError.
TEST(WsSession, ClientMessageParserSurvivesMutatedInput) {
  const std::vector<std::string> seeds = {R"({"type":"ping"})", R"({"type":"resync"})", R"({"type":"ping","x":[1,{"a":null}]})",
                                          R"([{"type":"ping"}])", "\"ping\"", "{}", "/ws?since=12&x=y"};
  std::mt19937 rng(1234);
  std::string alphabet = "{}[]\":,.-+eE0123456789 \\tnulrsype\xff\xc3";
  alphabet.push_back('\0');
  size_t accepted = 0;
  for (int round = 0; round < 20000; ++round) {
    std::string s = seeds[rng() % seeds.size()];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t pos = s.empty() ? 0 : rng() % (s.size() + 1);
      const char c = alphabet[rng() % alphabet.size()];
      switch (rng() % 3) {
        case 0:
          s.insert(s.begin() + static_cast<std::ptrdiff_t>(pos), c);
          break;
        case 1:
          if (pos < s.size()) s.erase(pos, 1);
          break;
        default:
          if (pos < s.size()) s[pos] = c;
      }
    }
    try {
      ParseClientMessage(s);
      ++accepted;
    } catch (const InputError&) {
    }
    try {
      ParseSinceParameter(s);
    } catch (const InputError&) {
    }
    OriginAllowed(s, "127.0.0.1:80", {});
    OriginAllowed(s, s, {"http://a"});
  }
  EXPECT_GT(accepted, 0u);  // some mutations stay valid messages
  EXPECT_EQ(ParseClientMessage(R"( {"type":"resync"} )").type, ClientMessage::Type::kResync);
  EXPECT_EQ(ParseSinceParameter("/ws?a=1&since=42"), 42u);
  EXPECT_EQ(ParseSinceParameter("/ws"), std::nullopt);
  EXPECT_THROW(ParseSinceParameter("/ws?since=1&since=2"), InputError);
  EXPECT_THROW(ParseSinceParameter("/ws?since=18446744073709551616"), InputError);
  EXPECT_EQ(ParseSinceParameter("/ws?since=18446744073709551615"), 18446744073709551615ull);
  EXPECT_TRUE(OriginAllowed("HTTP://Example.org:8080", "example.org:8080", {}));
  EXPECT_FALSE(OriginAllowed("null", "example.org", {}));
  EXPECT_FALSE(OriginAllowed("http://example.org.evil", "example.org", {}));
}

}  // namespace
}  // namespace vitrine::server
