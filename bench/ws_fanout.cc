// Fan-out of the live twin stream: N WebSocket clients on loopback receive 10 Hz updates of 200 twin
// objects (one delta message of ~26 KB per tick). Latency is measured from ingest (the moment a tick's
// batch is handed to StreamHub::Publish) to the client's receipt of the message carrying that tick's
// sequence number. Rows per client count, alternating in one process:
//   vitrine   StreamHub + ws_session (Beast) on one server io thread (--server-threads); the clients are
//             Beast WebSocket clients on one client io thread in this process.
//   mosq-ws   Mosquitto 2 (a real `mosquitto` process: its own temporary config with a plain MQTT and a
//             websockets listener on free loopback ports; stopped and removed at the end) as the peer on
//             the same messages: each tick's delta text, taken from a hub subscription, is published
//             (QoS 0, libmosquitto over plain MQTT) to one topic; the SAME Beast clients subscribe through
//             its websockets listener speaking MQTT 3.1.1 (subprotocol "mqtt").
//   mosq-tcp  the same broker and messages, clients are libmosquitto 2.0.11 clients over plain MQTT (its
//             client library has no WebSocket transport), driven by one epoll thread.
// Printed: p50/p99/max latency, messages delivered/expected over the measured ticks, the hub's
// dropped/coalesced counters, wall time, CPU of this process (clients + publisher + vitrine server), of
// the server alone (vitrine's io thread, or the mosquitto process from /proc) and of the client thread,
// and the median ratio of p99s. Debian's mosquitto 2.0.11 is built against libwebsockets 4.1 without
// external poll, whose writes of messages over ~4 KB stall (eclipse-mosquitto/mosquitto#2252): mosq-ws
// then delivers a fraction of the ticks seconds late, which the table shows as it is.
#include <CLI/CLI.hpp>
#include <mosquitto.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "vitrine/core/host_info.h"
#include "vitrine/server/twin_stream.h"
#include "vitrine/server/ws_session.h"

extern char** environ;

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using vitrine::server::StreamHub;
using vitrine::server::StreamUpdate;

int64_t NowNs() { return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count(); }

double ThreadCpuSeconds(pthread_t thread) {
  clockid_t id;
  if (pthread_getcpuclockid(thread, &id) != 0) return 0;
  timespec ts{};
  clock_gettime(id, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

double ProcessCpuOf(pid_t pid) {  // utime + stime of another process
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(in, line);
  const auto close = line.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(line.substr(close + 2));
  std::string field;
  double ut = 0, st = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) ut = std::stod(field);
    if (i == 15) st = std::stod(field);
  }
  return (ut + st) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Two distinct free loopback ports (both held open while chosen, so they differ).
std::pair<unsigned short, unsigned short> FreePorts() {
  net::io_context ioc;
  tcp::acceptor a(ioc, {net::ip::make_address("127.0.0.1"), 0}), b(ioc, {net::ip::make_address("127.0.0.1"), 0});
  return {a.local_endpoint().port(), b.local_endpoint().port()};
}

void RaiseFileLimit(size_t needed) {
  rlimit r{};
  getrlimit(RLIMIT_NOFILE, &r);
  r.rlim_cur = r.rlim_max;
  setrlimit(RLIMIT_NOFILE, &r);
  getrlimit(RLIMIT_NOFILE, &r);
  if (r.rlim_cur < needed)
    std::fprintf(stderr, "warning: RLIMIT_NOFILE is %llu, the largest run needs about %zu\n",
                 static_cast<unsigned long long>(r.rlim_cur), needed);
}

// The twin: 200 objects walking; one tick = the new state of every object.
struct Twin {
  explicit Twin(int n) : x(n), y(n), yaw(n) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0, 10);
    for (int i = 0; i < n; ++i) x[i] = u(rng), y[i] = u(rng), yaw[i] = u(rng);
  }
  std::vector<StreamUpdate> Tick(int tick) {
    std::vector<StreamUpdate> out;
    out.reserve(x.size());
    char buf[256];
    for (size_t i = 0; i < x.size(); ++i) {
      x[i] += 0.01 * std::cos(yaw[i]), y[i] += 0.01 * std::sin(yaw[i]), yaw[i] += 0.02;
      std::snprintf(buf, sizeof buf,
                    "{\"class\":\"%s\",\"mobility\":\"mobile\",\"x\":%.3f,\"y\":%.3f,\"yaw\":%.3f,"
                    "\"last_seen\":%.1f,\"camera\":\"cam0\"}",
                    i % 3 ? "chair" : "person", x[i], y[i], yaw[i], tick * 0.1);
      out.push_back({"twin/" + std::to_string(i), buf, false});
    }
    return out;
  }
  std::vector<double> x, y, yaw;
};

// What every client records: latency samples of measured ticks, message counts.
struct Recorder {
  explicit Recorder(size_t max_seq) : ingest_ns(max_seq + 2) {
    for (auto& t : ingest_ns) t.store(0);
  }
  std::vector<std::atomic<int64_t>> ingest_ns;  // by sequence number; 0 = not a measured tick
  std::vector<double> latency_ms;               // only touched by the one client thread
  uint64_t received = 0, coalesced_msgs = 0;

  void OnMessage(const char* data, size_t size, int64_t now) {
    // Messages start with {"type":"delta","seq":N (hub) — the same text reaches mosquitto clients.
    static constexpr char kDelta[] = "{\"type\":\"delta\",\"seq\":";
    if (size < sizeof kDelta || std::memcmp(data, kDelta, sizeof kDelta - 1) != 0) return;
    const uint64_t seq = std::strtoull(data + sizeof kDelta - 1, nullptr, 10);
    if (seq >= ingest_ns.size()) return;
    const int64_t t0 = ingest_ns[seq].load(std::memory_order_acquire);
    if (t0 == 0) return;
    ++received;
    const std::string_view head(data, std::min<size_t>(size, 96));
    if (head.find("\"coalesced\":true") != std::string_view::npos) ++coalesced_msgs;
    latency_ms.push_back((now - t0) * 1e-6);
  }
};

struct Row {
  std::string system;
  int clients = 0;
  double p50 = 0, p99 = 0, max = 0;
  uint64_t delivered = 0, expected = 0, coalesced_msgs = 0, hub_coalesced = 0, hub_dropped = 0;
  double wall = 0, cpu = 0, server_cpu = 0, client_cpu = 0;
  bool ok = true;
  std::string note;
};

double Percentile(std::vector<double>& v, double p) {
  if (v.empty()) return NAN;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

struct RunConfig {
  int clients = 100, objects = 200, warmup_ticks = 10, ticks = 50;
  size_t client_buffer = vitrine::server::StreamOptions{}.client_buffer;
  double hz = 10;
};

// Publishes warm-up + measured ticks at `hz`; `on_batch(seq)` runs after each Publish.
template <typename After>
void PublishTicks(StreamHub& hub, Recorder& rec, const RunConfig& rc, After&& after) {
  Twin twin(rc.objects);
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rc.hz));
  auto next = Clock::now();
  for (int t = 1; t <= rc.warmup_ticks + rc.ticks; ++t) {
    std::this_thread::sleep_until(next);
    next += period;
    auto batch = twin.Tick(t);
    const uint64_t expect_seq = hub.sequence() + 1;
    if (t > rc.warmup_ticks && expect_seq < rec.ingest_ns.size())
      rec.ingest_ns[expect_seq].store(NowNs(), std::memory_order_release);
    const uint64_t seq = hub.Publish(std::move(batch));
    after(seq);
  }
}

void Summarise(Row& row, Recorder& rec, const RunConfig& rc) {
  row.delivered = rec.received;
  row.coalesced_msgs = rec.coalesced_msgs;
  row.expected = static_cast<uint64_t>(rc.clients) * rc.ticks;
  row.p50 = Percentile(rec.latency_ms, 0.50);
  row.p99 = Percentile(rec.latency_ms, 0.99);
  row.max = rec.latency_ms.empty() ? NAN : *std::max_element(rec.latency_ms.begin(), rec.latency_ms.end());
}

// ---- vitrine ---------------------------------------------------------------------------------------

// Minimal upgrade-only listener (the bench measures the stream, not the HTTP router).
class Listener {
 public:
  Listener(net::io_context& ioc, std::shared_ptr<StreamHub> hub) : ioc_(ioc), hub_(std::move(hub)), acceptor_(ioc) {
    acceptor_.open(tcp::v4());
    acceptor_.set_option(net::socket_base::reuse_address(true));
    acceptor_.bind({net::ip::make_address("127.0.0.1"), 0});
    acceptor_.listen(4096);
    port = acceptor_.local_endpoint().port();
    Accept();
  }
  unsigned short port = 0;

 private:
  struct Pending {
    explicit Pending(tcp::socket s) : stream(std::move(s)) {}
    beast::tcp_stream stream;
    beast::flat_buffer buffer;
    http::request<http::string_body> request;
  };
  void Accept() {
    acceptor_.async_accept(net::make_strand(ioc_), [this](beast::error_code ec, tcp::socket s) {
      if (ec) return;
      s.set_option(tcp::no_delay(true));
      auto p = std::make_shared<Pending>(std::move(s));
      http::async_read(p->stream, p->buffer, p->request, [this, p](beast::error_code ec, size_t) {
        if (ec || !websocket::is_upgrade(p->request)) return;
        vitrine::server::WsOptions o;
        o.ping_interval_s = 30;
        vitrine::server::StartWebSocketSession(std::move(p->stream), std::move(p->request), hub_, o);
      });
      Accept();
    });
  }
  net::io_context& ioc_;
  std::shared_ptr<StreamHub> hub_;
  tcp::acceptor acceptor_;
};

// A Beast WebSocket client. Plain mode: reads the stream's JSON text messages (vitrine). MQTT mode: the
// same client speaking MQTT 3.1.1 over WebSocket (subprotocol "mqtt", binary frames) to Mosquitto's
// websockets listener: CONNECT, SUBSCRIBE (QoS 0), then PUBLISH packets whose payload is the same text.
class WsClient : public std::enable_shared_from_this<WsClient> {
 public:
  WsClient(net::io_context& ioc, Recorder& rec, std::atomic<int>& ready, std::string mqtt_topic = "",
           std::string mqtt_id = "")
      : ws_(ioc), rec_(rec), ready_(ready), topic_(std::move(mqtt_topic)), id_(std::move(mqtt_id)) {}
  void Start(unsigned short port) {
    auto& sock = beast::get_lowest_layer(ws_).socket();
    sock.async_connect({net::ip::make_address("127.0.0.1"), port}, [self = shared_from_this(), port](beast::error_code ec) {
      if (ec) return self->Fail("connect", ec);
      beast::get_lowest_layer(self->ws_).socket().set_option(tcp::no_delay(true));
      const bool mqtt = !self->topic_.empty();
      if (mqtt)
        self->ws_.set_option(websocket::stream_base::decorator(
            [](websocket::request_type& req) { req.set(http::field::sec_websocket_protocol, "mqtt"); }));
      self->ws_.async_handshake("127.0.0.1:" + std::to_string(port), mqtt ? "/mqtt" : "/ws",
                                [self](beast::error_code ec) {
                                  if (ec) return self->Fail("handshake", ec);
                                  if (!self->topic_.empty()) self->SendMqttHello();
                                  self->Read();
                                });
    });
  }
  void Stop() {
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
  }

 private:
  static void AppendString(std::string& out, const std::string& s) {
    out += static_cast<char>(s.size() >> 8);
    out += static_cast<char>(s.size() & 0xff);
    out += s;
  }
  static std::string Packet(uint8_t type_flags, const std::string& body) {
    std::string out(1, static_cast<char>(type_flags));
    size_t n = body.size();
    do {
      uint8_t b = n % 128;
      n /= 128;
      if (n) b |= 0x80;
      out += static_cast<char>(b);
    } while (n);
    return out + body;
  }
  void SendMqttHello() {
    std::string connect;
    AppendString(connect, "MQTT");
    connect += '\x04';                  // protocol level 3.1.1
    connect += '\x02';                  // clean session
    connect += std::string("\x02\x58", 2);  // keep-alive 600 s
    AppendString(connect, id_);
    std::string subscribe = std::string("\x00\x01", 2);  // packet id 1
    AppendString(subscribe, topic_);
    subscribe += '\x00';  // QoS 0
    hello_ = Packet(0x10, connect) + Packet(0x82, subscribe);
    ws_.binary(true);
    ws_.async_write(net::buffer(hello_), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) self->Fail("mqtt hello", ec);
    });
  }
  // MQTT packets may span WebSocket messages or share one: reassemble, then hand PUBLISH payloads on.
  void OnMqttBytes(const char* data, size_t size, int64_t now) {
    mqtt_buf_.append(data, size);
    size_t pos = 0;
    while (mqtt_buf_.size() - pos >= 2) {
      size_t len = 0, shift = 0, i = pos + 1;
      bool complete = false;
      while (i < mqtt_buf_.size() && shift <= 21) {
        const auto b = static_cast<uint8_t>(mqtt_buf_[i++]);
        len |= static_cast<size_t>(b & 0x7f) << shift;
        shift += 7;
        if (!(b & 0x80)) {
          complete = true;
          break;
        }
      }
      if (!complete || mqtt_buf_.size() - i < len) break;
      const auto type = static_cast<uint8_t>(mqtt_buf_[pos]) >> 4;
      if (type == 3 && len >= 2) {  // PUBLISH, QoS 0: topic, then the payload
        const size_t topic_len = (static_cast<uint8_t>(mqtt_buf_[i]) << 8) | static_cast<uint8_t>(mqtt_buf_[i + 1]);
        if (2 + topic_len <= len) rec_.OnMessage(mqtt_buf_.data() + i + 2 + topic_len, len - 2 - topic_len, now);
      } else if (type == 9 && !got_first_) {  // SUBACK
        got_first_ = true;
        ready_.fetch_add(1);
      }
      pos = i + len;
    }
    mqtt_buf_.erase(0, pos);
  }
  void Read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return;
      const auto data = self->buffer_.cdata();
      const int64_t now = NowNs();
      if (!self->topic_.empty()) {
        self->OnMqttBytes(static_cast<const char*>(data.data()), data.size(), now);
      } else {
        self->rec_.OnMessage(static_cast<const char*>(data.data()), data.size(), now);
        if (!self->got_first_) {
          self->got_first_ = true;
          self->ready_.fetch_add(1);
        }
      }
      self->buffer_.consume(self->buffer_.size());
      self->Read();
    });
  }
  void Fail(const char* what, beast::error_code ec) {
    std::fprintf(stderr, "client %s: %s\n", what, ec.message().c_str());
  }
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  Recorder& rec_;
  std::atomic<int>& ready_;
  std::string topic_, id_, hello_, mqtt_buf_;
  bool got_first_ = false;
};

// N Beast clients on one io thread; returns once `ready` reached N or 60 s passed.
struct ClientPool {
  ClientPool(int n, unsigned short port, Recorder& rec, const std::string& mqtt_topic) : guard(net::make_work_guard(ioc)) {
    for (int i = 0; i < n; ++i) {
      clients.push_back(std::make_shared<WsClient>(ioc, rec, ready, mqtt_topic, "sub" + std::to_string(i)));
      net::post(ioc, [c = clients.back(), port] { c->Start(port); });
    }
    thread = std::thread([this] { ioc.run(); });
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (ready.load() < n && Clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  void Stop() {  // joins the client thread: the Recorder may be read afterwards
    net::post(ioc, [this] {
      for (auto& c : clients) c->Stop();
    });
    guard.reset();
    thread.join();
  }
  double CpuSeconds() { return ThreadCpuSeconds(thread.native_handle()); }
  net::io_context ioc{1};
  net::executor_work_guard<net::io_context::executor_type> guard;
  std::atomic<int> ready{0};
  std::vector<std::shared_ptr<WsClient>> clients;
  std::thread thread;
};

Row RunVitrine(const RunConfig& rc, int server_threads) {
  Row row{"vitrine", rc.clients};
  vitrine::server::StreamOptions so;
  so.client_buffer = rc.client_buffer;
  auto hub = std::make_shared<StreamHub>(so);
  Recorder rec(static_cast<size_t>(rc.warmup_ticks + rc.ticks) + 2);
  net::io_context server_ioc(server_threads);
  auto server_guard = net::make_work_guard(server_ioc);
  Listener listener(server_ioc, hub);
  std::vector<std::thread> server_threads_v;
  for (int i = 0; i < server_threads; ++i) server_threads_v.emplace_back([&] { server_ioc.run(); });
  ClientPool pool(rc.clients, listener.port, rec, "");
  if (pool.ready.load() < rc.clients) row.note = "only " + std::to_string(pool.ready.load()) + " connected";

  double server_cpu0 = 0;
  for (auto& t : server_threads_v) server_cpu0 += ThreadCpuSeconds(t.native_handle());
  const double cpu0 = vitrine::ProcessCpuSeconds(), client_cpu0 = pool.CpuSeconds();
  const auto wall0 = Clock::now();
  PublishTicks(*hub, rec, rc, [](uint64_t) {});
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the tail
  row.wall = std::chrono::duration<double>(Clock::now() - wall0).count();
  row.cpu = vitrine::ProcessCpuSeconds() - cpu0;
  row.client_cpu = pool.CpuSeconds() - client_cpu0;
  for (auto& t : server_threads_v) row.server_cpu += ThreadCpuSeconds(t.native_handle());
  row.server_cpu -= server_cpu0;
  const auto counters = hub->counters();
  row.hub_coalesced = counters.coalesced;
  row.hub_dropped = counters.dropped;
  pool.Stop();
  server_ioc.stop();
  for (auto& t : server_threads_v) t.join();
  Summarise(row, rec, rc);
  return row;
}

// ---- mosquitto -------------------------------------------------------------------------------------

class MosquittoBroker {
 public:
  MosquittoBroker(const std::string& binary, size_t max_clients) {
    char tmpl[] = "/tmp/vitrine-ws-fanout-XXXXXX";
    if (!mkdtemp(tmpl)) throw std::runtime_error("mkdtemp failed");
    dir_ = tmpl;
    std::tie(mqtt_port, ws_port) = FreePorts();
    const std::string conf = dir_ + "/mosquitto.conf";
    std::ofstream(conf) << "# written by bench_ws_fanout; removed at exit\n"
                        << "persistence false\nallow_anonymous true\nlog_dest stderr\nlog_type error\nlog_type warning\n"
                        << "set_tcp_nodelay true\n"
                        << "listener " << mqtt_port << " 127.0.0.1\nmax_connections " << max_clients + 16 << "\n"
                        << "listener " << ws_port << " 127.0.0.1\nprotocol websockets\nsocket_domain ipv4\n"
                        << "max_connections " << max_clients + 16 << "\n";
    std::vector<std::string> args = {binary, "-c", conf};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid, binary.c_str(), nullptr, nullptr, argv.data(), environ) != 0)
      throw std::runtime_error("cannot start " + binary);
    // Ready when both ports accept (the websockets listener opens after the MQTT one).
    for (int i = 0; i < 200; ++i) {
      net::io_context ioc;
      tcp::socket s(ioc), w(ioc);
      beast::error_code ec, wec;
      s.connect({net::ip::make_address("127.0.0.1"), mqtt_port}, ec);
      w.connect({net::ip::make_address("127.0.0.1"), ws_port}, wec);
      if (!ec && !wec) return;
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        pid = 0;
        throw std::runtime_error("mosquitto exited at start (see its log above)");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    throw std::runtime_error("mosquitto did not open its port");
  }
  ~MosquittoBroker() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      int status = 0;
      waitpid(pid, &status, 0);
    }
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  pid_t pid = 0;
  unsigned short mqtt_port = 0, ws_port = 0;

 private:
  std::string dir_;
};

struct MqttClient {
  mosquitto* m = nullptr;
  Recorder* rec = nullptr;
  std::atomic<bool> subscribed{false};
};

void OnMqttMessage(mosquitto*, void* obj, const mosquitto_message* msg) {
  auto* c = static_cast<MqttClient*>(obj);
  c->rec->OnMessage(static_cast<const char*>(msg->payload), static_cast<size_t>(msg->payloadlen), NowNs());
}
void OnMqttSubscribe(mosquitto*, void* obj, int, int, const int*) { static_cast<MqttClient*>(obj)->subscribed = true; }

// libmosquitto subscribers over plain MQTT, driven by one epoll thread (non-threaded clients).
struct MqttPool {
  MqttPool(int n, unsigned short port, Recorder& rec, const char* topic, std::string& note) : clients(static_cast<size_t>(n)) {
    ep = epoll_create1(0);
    for (size_t i = 0; i < clients.size(); ++i) {
      MqttClient& c = clients[i];
      c.rec = &rec;
      c.m = mosquitto_new(("sub" + std::to_string(i)).c_str(), true, &c);
      mosquitto_int_option(c.m, MOSQ_OPT_TCP_NODELAY, 1);
      mosquitto_message_callback_set(c.m, OnMqttMessage);
      mosquitto_subscribe_callback_set(c.m, OnMqttSubscribe);
      if (mosquitto_connect(c.m, "127.0.0.1", port, 600) != MOSQ_ERR_SUCCESS) {
        note = "connect failed at client " + std::to_string(i);
        break;
      }
      mosquitto_subscribe(c.m, nullptr, topic, 0);
      epoll_event ev{};
      ev.events = EPOLLIN;
      ev.data.ptr = &c;
      epoll_ctl(ep, EPOLL_CTL_ADD, mosquitto_socket(c.m), &ev);
    }
    thread = std::thread([this] {
      std::vector<epoll_event> events(1024);
      auto last_misc = Clock::now();
      while (!stop.load(std::memory_order_relaxed)) {
        const int k = epoll_wait(ep, events.data(), static_cast<int>(events.size()), 20);
        for (int i = 0; i < k; ++i) mosquitto_loop_read(static_cast<MqttClient*>(events[i].data.ptr)->m, 16);
        for (auto& c : clients)  // CONNECT/SUBSCRIBE, then nothing: writes are rare
          if (c.m && mosquitto_want_write(c.m)) mosquitto_loop_write(c.m, 1);
        if (Clock::now() - last_misc > std::chrono::seconds(1)) {
          for (auto& c : clients)
            if (c.m) mosquitto_loop_misc(c.m);
          last_misc = Clock::now();
        }
      }
    });
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (Subscribed() < n && Clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  int Subscribed() const {
    return static_cast<int>(
        std::count_if(clients.begin(), clients.end(), [](const MqttClient& c) { return c.subscribed.load(); }));
  }
  void Stop() {
    stop = true;
    thread.join();
    for (auto& c : clients)
      if (c.m) mosquitto_destroy(c.m);
    close(ep);
  }
  double CpuSeconds() { return ThreadCpuSeconds(thread.native_handle()); }
  std::vector<MqttClient> clients;
  int ep = -1;
  std::atomic<bool> stop{false};
  std::thread thread;
};

// Mosquitto as the peer: `websocket` = the same Beast clients over its websockets listener (MQTT 3.1.1
// framing), else libmosquitto clients over plain MQTT.
Row RunMosquitto(const RunConfig& rc, const std::string& binary, bool websocket) {
  Row row{websocket ? "mosq-ws" : "mosq-tcp", rc.clients};
  Recorder rec(static_cast<size_t>(rc.warmup_ticks + rc.ticks) + 2);
  MosquittoBroker broker(binary, static_cast<size_t>(rc.clients));
  const char* topic = "vitrine/twin";

  // Publisher: a threaded libmosquitto client over plain MQTT, created first: its loop thread uses
  // select(), which needs a descriptor below FD_SETSIZE. Each tick's delta text comes from a hub
  // subscription, so the broker carries exactly the bytes vitrine's clients get.
  mosquitto* pub = mosquitto_new("publisher", true, nullptr);
  mosquitto_int_option(pub, MOSQ_OPT_TCP_NODELAY, 1);
  if (const int rc_pub = mosquitto_connect(pub, "127.0.0.1", broker.mqtt_port, 600); rc_pub != MOSQ_ERR_SUCCESS)
    row.note += " publisher connect: " + std::string(mosquitto_strerror(rc_pub));
  mosquitto_loop_start(pub);

  std::unique_ptr<ClientPool> ws_pool;
  std::unique_ptr<MqttPool> tcp_pool;
  int ready = 0;
  if (websocket) {
    ws_pool = std::make_unique<ClientPool>(rc.clients, broker.ws_port, rec, topic);
    ready = ws_pool->ready.load();
  } else {
    tcp_pool = std::make_unique<MqttPool>(rc.clients, broker.mqtt_port, rec, topic, row.note);
    ready = tcp_pool->Subscribed();
  }
  if (ready < rc.clients) row.note += " only " + std::to_string(ready) + " subscribed";
  auto client_cpu = [&] { return ws_pool ? ws_pool->CpuSeconds() : tcp_pool->CpuSeconds(); };

  StreamHub hub;
  auto sub = hub.Subscribe(std::nullopt, [] {});
  (void)sub->Take();  // the (empty) snapshot
  int publish_errors = 0;
  const double broker_cpu0 = ProcessCpuOf(broker.pid);
  const double cpu0 = vitrine::ProcessCpuSeconds(), client_cpu0 = client_cpu();
  const auto wall0 = Clock::now();
  PublishTicks(hub, rec, rc, [&](uint64_t) {
    while (auto text = sub->Take())
      if (mosquitto_publish(pub, nullptr, topic, static_cast<int>((*text)->size()), (*text)->data(), 0, false) !=
          MOSQ_ERR_SUCCESS)
        ++publish_errors;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  row.wall = std::chrono::duration<double>(Clock::now() - wall0).count();
  row.cpu = vitrine::ProcessCpuSeconds() - cpu0;
  row.client_cpu = client_cpu() - client_cpu0;
  row.server_cpu = ProcessCpuOf(broker.pid) - broker_cpu0;
  if (publish_errors) row.note += " " + std::to_string(publish_errors) + " publish errors";

  if (ws_pool) ws_pool->Stop();
  if (tcp_pool) tcp_pool->Stop();
  mosquitto_disconnect(pub);
  mosquitto_loop_stop(pub, false);
  mosquitto_destroy(pub);
  Summarise(row, rec, rc);
  return row;
}

void PrintRow(const Row& r) {
  std::printf("| %-9s | %6d | %7.2f | %7.2f | %7.2f | %9llu / %-9llu | %8llu | %9llu | %5.1f | %6.2f | %6.2f | %6.2f | %s\n",
              r.system.c_str(), r.clients, r.p50, r.p99, r.max, static_cast<unsigned long long>(r.delivered),
              static_cast<unsigned long long>(r.expected), static_cast<unsigned long long>(r.hub_dropped),
              static_cast<unsigned long long>(r.hub_coalesced), r.wall, r.cpu, r.server_cpu, r.client_cpu,
              r.note.c_str());
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"WebSocket fan-out of the twin stream vs Mosquitto 2 (N loopback clients, 10 Hz x 200 objects)"};
  std::vector<int> counts = {100, 1000};
  bool with_5000 = false, skip_mosquitto = false, skip_tcp = false;
  RunConfig rc;
  double seconds = 5, warmup = 1;
  int server_threads = 1, rounds = 2;
  std::string mosquitto_bin = "/usr/sbin/mosquitto";
  app.add_option("--clients", counts, "Client counts to run")->capture_default_str();
  app.add_flag("--with-5000", with_5000, "Also run 5,000 clients");
  app.add_option("--objects", rc.objects, "Twin objects per tick")->capture_default_str();
  app.add_option("--hz", rc.hz, "Ticks per second")->capture_default_str();
  app.add_option("--seconds", seconds, "Measured seconds per run")->capture_default_str();
  app.add_option("--warmup", warmup, "Unmeasured seconds before")->capture_default_str();
  app.add_option("--client-buffer", rc.client_buffer, "vitrine: messages buffered per client before coalescing")
      ->capture_default_str();
  app.add_option("--rounds", rounds, "Alternating rounds per client count")->capture_default_str();
  app.add_option("--server-threads", server_threads, "vitrine server io threads (mosquitto has one)")->capture_default_str();
  app.add_option("--mosquitto", mosquitto_bin, "mosquitto binary")->capture_default_str();
  app.add_flag("--skip-mosquitto", skip_mosquitto, "Only the vitrine rows");
  app.add_flag("--skip-tcp", skip_tcp, "No mosq-tcp rows (libmosquitto clients over plain MQTT)");
  CLI11_PARSE(app, argc, argv);
  const std::string host = vitrine::DescribeHost();  // load before our own work
  if (with_5000) counts.push_back(5000);
  rc.ticks = std::max(1, static_cast<int>(std::lround(seconds * rc.hz)));
  rc.warmup_ticks = std::max(0, static_cast<int>(std::lround(warmup * rc.hz)));
  RaiseFileLimit(static_cast<size_t>(*std::max_element(counts.begin(), counts.end())) * 2 + 64);
  signal(SIGPIPE, SIG_IGN);
  mosquitto_lib_init();

  std::printf("# %s\n", host.c_str());
  std::printf("# %d objects at %.0f Hz, %.1f s measured after %.1f s warm-up, %d alternating rounds; latency = ingest "
              "(Publish) -> client receipt. vitrine: StreamHub + ws_session on %d server io thread(s), client buffer %zu. mosq-ws: "
              "%s, 1 process, its websockets listener, the same Beast clients speaking MQTT 3.1.1 (QoS 0). "
              "mosq-tcp: libmosquitto clients over plain MQTT. Clients: 1 io thread in this process. CPU s = this "
              "process (clients, publisher, vitrine server); srv = server thread or mosquitto process; cli = client "
              "thread\n",
              rc.objects, rc.hz, seconds, warmup, rounds, server_threads, rc.client_buffer, mosquitto_bin.c_str());
  std::printf("| system    | client | p50 ms  | p99 ms  | max ms  | delivered / expected  | dropped  | coalesced | wall  | CPU s  | srv s  | cli s  | note\n");
  std::printf("|-----------|--------|---------|---------|---------|-----------------------|----------|-----------|-------|--------|--------|--------|\n");
  std::vector<std::string> summary;
  for (int n : counts) {
    rc.clients = n;
    std::vector<double> ratios, tcp_ratios;
    std::string undefined;  // peers whose p99 is not defined (under 99 % of the ticks delivered)
    for (int round = 0; round < rounds; ++round) {
      const Row v = RunVitrine(rc, server_threads);
      PrintRow(v);
      if (skip_mosquitto) continue;
      for (bool ws : {true, false}) {
        if (!ws && skip_tcp) continue;
        try {
          const Row m = RunMosquitto(rc, mosquitto_bin, ws);
          PrintRow(m);
          if (m.delivered * 100 >= m.expected * 99)
            (ws ? ratios : tcp_ratios).push_back(m.p99 / v.p99);
          else
            undefined += std::string(" ") + (ws ? "mosq-ws" : "mosq-tcp") + " delivered " +
                         std::to_string(m.delivered) + " of " + std::to_string(m.expected) + ";";
        } catch (const std::exception& e) {
          std::printf("| %-9s | %6d | failed: %s\n", ws ? "mosq-ws" : "mosq-tcp", n, e.what());
        }
      }
    }
    auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      const size_t h = v.size() / 2;
      const double m = v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.2f", m);
      return std::string(buf) + " (median of " + std::to_string(v.size()) + ")";
    };
    std::string line = "# " + std::to_string(n) + " clients:";
    if (!ratios.empty()) line += " p99 mosq-ws / vitrine = " + median(ratios) + ";";
    if (!tcp_ratios.empty()) line += " p99 mosq-tcp / vitrine = " + median(tcp_ratios) + ";";
    if (!undefined.empty()) line += " no p99 ratio where a peer delivered under 99 % of the ticks:" + undefined;
    if (!skip_mosquitto) summary.push_back(line);
  }
  for (const auto& line : summary) std::printf("%s\n", line.c_str());
  std::printf("# process CPU at end: %.2f s\n", vitrine::ProcessCpuSeconds());
  mosquitto_lib_cleanup();
  return 0;
}
