#include "vitrine/server/metrics.h"

#include <gtest/gtest.h>

#include <regex>

#include "vitrine/server/server_test_util.h"

namespace vitrine::server {
namespace {

using testing::Fetch;
using testing::TestServer;

// The value of one sample line ("name{labels} value"), -1 when absent.
double Sample(const std::string& text, const std::string& name) {
  const size_t p = text.find("\n" + name + " ");
  if (p == std::string::npos) return -1;
  return std::stod(text.substr(p + name.size() + 2));
}

TEST(ServerMetrics, HistogramIsCumulativeAndRatesFollowTheCounter) {
  ServerMetrics m;
  m.ObserveRequest(0.0003, 200);
  m.ObserveRequest(0.003, 200);
  m.ObserveRequest(0.3, 404);
  m.ObserveRequest(99, 500);  // beyond every bucket: only +Inf
  StreamHub::Counters c;
  c.messages = 100;
  c.clients = 3;
  const std::string first = "\n" + m.Exposition(c, 12, 1000.0);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_bucket{le=\"0.0005\"}"), 1);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_bucket{le=\"0.005\"}"), 2);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_bucket{le=\"0.5\"}"), 3);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_bucket{le=\"5\"}"), 3);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_bucket{le=\"+Inf\"}"), 4);
  EXPECT_EQ(Sample(first, "vitrine_http_request_duration_seconds_count"), 4);
  EXPECT_NEAR(Sample(first, "vitrine_http_request_duration_seconds_sum"), 99.3033, 1e-4);
  EXPECT_EQ(Sample(first, "vitrine_http_requests_total{code=\"200\"}"), 2);
  EXPECT_EQ(Sample(first, "vitrine_http_requests_total{code=\"404\"}"), 1);
  EXPECT_EQ(Sample(first, "vitrine_ws_clients"), 3);
  EXPECT_EQ(Sample(first, "vitrine_stream_messages_per_second"), 0);  // no previous scrape
  c.messages = 150;
  const std::string second = "\n" + m.Exposition(c, 14, 1002.0);
  EXPECT_NEAR(Sample(second, "vitrine_stream_messages_per_second"), 25, 1e-9);
  EXPECT_EQ(Sample(second, "vitrine_uptime_seconds"), 14);
  // Every sample line's metric has HELP and TYPE.
  std::smatch mt;
  std::string rest = second;
  while (std::regex_search(rest, mt, std::regex("\n(vitrine_[a-z_]+?)(_bucket|_sum|_count)?(\\{[^}]*\\})? [-0-9.e+]+"))) {
    const std::string family = mt[1].str();
    EXPECT_NE(second.find("# TYPE " + family + " "), std::string::npos) << family;
    rest = mt.suffix();
  }
}

TEST(ServerMetrics, ServedAtMetricsCountingRequests) {
  TestServer server;
  ASSERT_EQ(Fetch(server.port(), "GET", "/api/v1/health").status, 200);
  ASSERT_EQ(Fetch(server.port(), "GET", "/api/v1/exhibits/987654").status, 404);
  const auto r = Fetch(server.port(), "GET", "/metrics");
  ASSERT_EQ(r.status, 200) << r.body;
  const std::string text = "\n" + r.body;
  EXPECT_GE(Sample(text, "vitrine_http_requests_total{code=\"200\"}"), 1) << r.body;
  EXPECT_GE(Sample(text, "vitrine_http_requests_total{code=\"404\"}"), 1) << r.body;
  EXPECT_GE(Sample(text, "vitrine_http_request_duration_seconds_count"), 2) << r.body;
  EXPECT_EQ(Sample(text, "vitrine_ws_clients"), 0) << r.body;
}

}  // namespace
}  // namespace vitrine::server
