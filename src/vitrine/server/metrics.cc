#include "vitrine/server/metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace vitrine::server {

void ServerMetrics::ObserveRequest(double seconds, int status) {
  if (!std::isfinite(seconds) || seconds < 0) seconds = 0;
  std::lock_guard lock(mutex_);
  const auto it = std::lower_bound(kBuckets.begin(), kBuckets.end(), seconds);
  if (it != kBuckets.end()) bucket_counts_[static_cast<size_t>(it - kBuckets.begin())]++;
  count_++;
  sum_ += seconds;
  by_status_[status]++;
}

uint64_t ServerMetrics::requests() const {
  std::lock_guard lock(mutex_);
  return count_;
}

std::string ServerMetrics::Exposition(const StreamHub::Counters& stream, double uptime_s, double now_s) {
  std::lock_guard lock(mutex_);
  std::string s;
  s += "# HELP vitrine_http_request_duration_seconds Time to route and handle a request.\n";
  s += "# TYPE vitrine_http_request_duration_seconds histogram\n";
  uint64_t cumulative = 0;
  for (size_t i = 0; i < kBuckets.size(); ++i) {
    cumulative += bucket_counts_[i];
    s += fmt::format("vitrine_http_request_duration_seconds_bucket{{le=\"{}\"}} {}\n", kBuckets[i], cumulative);
  }
  s += fmt::format("vitrine_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {}\n", count_);
  s += fmt::format("vitrine_http_request_duration_seconds_sum {:.6f}\n", sum_);
  s += fmt::format("vitrine_http_request_duration_seconds_count {}\n", count_);
  s += "# HELP vitrine_http_requests_total Requests answered, by status code.\n";
  s += "# TYPE vitrine_http_requests_total counter\n";
  for (const auto& [code, n] : by_status_) s += fmt::format("vitrine_http_requests_total{{code=\"{}\"}} {}\n", code, n);
  s += "# HELP vitrine_ws_clients WebSocket clients subscribed to the live stream.\n";
  s += "# TYPE vitrine_ws_clients gauge\n";
  s += fmt::format("vitrine_ws_clients {}\n", stream.clients);
  s += "# HELP vitrine_stream_messages_total Stream messages taken by clients.\n";
  s += "# TYPE vitrine_stream_messages_total counter\n";
  s += fmt::format("vitrine_stream_messages_total {}\n", stream.messages);
  s += "# HELP vitrine_stream_coalesced_total Object updates overwritten by a newer state before a slow client got them.\n";
  s += "# TYPE vitrine_stream_coalesced_total counter\n";
  s += fmt::format("vitrine_stream_coalesced_total {}\n", stream.coalesced);
  s += "# HELP vitrine_stream_dropped_total Deltas folded into a coalesced delta for a slow client (queue drops).\n";
  s += "# TYPE vitrine_stream_dropped_total counter\n";
  s += fmt::format("vitrine_stream_dropped_total {}\n", stream.dropped);
  const double dt = last_scrape_s_ < 0 ? 0 : now_s - last_scrape_s_;
  const double rate = dt > 0 && stream.messages >= last_messages_ ? (stream.messages - last_messages_) / dt : 0;
  last_scrape_s_ = now_s;
  last_messages_ = stream.messages;
  s += "# HELP vitrine_stream_messages_per_second Stream messages per second since the previous scrape.\n";
  s += "# TYPE vitrine_stream_messages_per_second gauge\n";
  s += fmt::format("vitrine_stream_messages_per_second {:.3f}\n", rate);
  s += "# HELP vitrine_uptime_seconds Seconds since the server started.\n";
  s += "# TYPE vitrine_uptime_seconds gauge\n";
  s += fmt::format("vitrine_uptime_seconds {:.3f}\n", uptime_s);
  return s;
}

}  // namespace vitrine::server
