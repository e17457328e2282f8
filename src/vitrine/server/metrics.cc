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
  const auto family = [&s](const char* name, const char* type, const char* help) {
    s += fmt::format("# HELP {} {}\n# TYPE {} {}\n", name, help, name, type);
  };
  family("vitrine_http_request_duration_seconds", "histogram", "Time to route and handle a request.");
  uint64_t cumulative = 0;
  for (size_t i = 0; i < kBuckets.size(); ++i) {
    cumulative += bucket_counts_[i];
    s += fmt::format("vitrine_http_request_duration_seconds_bucket{{le=\"{}\"}} {}\n", kBuckets[i], cumulative);
  }
  s += fmt::format("vitrine_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {}\n", count_);
  s += fmt::format("vitrine_http_request_duration_seconds_sum {:.6f}\n", sum_);
  s += fmt::format("vitrine_http_request_duration_seconds_count {}\n", count_);
  family("vitrine_http_requests_total", "counter", "Requests answered, by status code.");
  for (const auto& [code, n] : by_status_) s += fmt::format("vitrine_http_requests_total{{code=\"{}\"}} {}\n", code, n);
  const double dt = last_scrape_s_ < 0 ? 0 : now_s - last_scrape_s_;
  const double rate = dt > 0 && stream.messages >= last_messages_ ? (stream.messages - last_messages_) / dt : 0;
  last_scrape_s_ = now_s;
  last_messages_ = stream.messages;
  const auto sample = [&](const char* name, const char* type, const char* help, const std::string& value) {
    family(name, type, help);
    s += fmt::format("{} {}\n", name, value);
  };
  sample("vitrine_ws_clients", "gauge", "WebSocket clients subscribed to the live stream.", std::to_string(stream.clients));
  sample("vitrine_stream_messages_total", "counter", "Stream messages taken by clients.", std::to_string(stream.messages));
  sample("vitrine_stream_coalesced_total", "counter",
         "Object updates overwritten by a newer state before a slow client got them.", std::to_string(stream.coalesced));
  sample("vitrine_stream_dropped_total", "counter", "Deltas folded into a coalesced delta for a slow client (queue drops).",
         std::to_string(stream.dropped));
  sample("vitrine_stream_messages_per_second", "gauge", "Stream messages per second since the previous scrape.",
         fmt::format("{:.3f}", rate));
  sample("vitrine_uptime_seconds", "gauge", "Seconds since the server started.", fmt::format("{:.3f}", uptime_s));
  return s;
}

}  // namespace vitrine::server
