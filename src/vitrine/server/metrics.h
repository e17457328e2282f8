#pragma once
// What `GET /metrics` reports, in Prometheus' text exposition format (version 0.0.4): request latency
// as a histogram, requests by status code, the live stream's clients and message counters, and the
// stream's messages per second since the previous scrape. Thread-safe; no network headers.
#include <array>
#include <map>
#include <mutex>
#include <string>

#include "vitrine/server/twin_stream.h"

namespace vitrine::server {

class ServerMetrics {
 public:
  // Upper bounds of the latency buckets, in seconds (+Inf is implied).
  static constexpr std::array<double, 12> kBuckets{0.0005, 0.001, 0.002, 0.005, 0.01, 0.02,
                                                    0.05,   0.1,   0.2,   0.5,   1.0,  5.0};

  // One handled request: how long routing and handling took, and the status answered.
  void ObserveRequest(double seconds, int status);

  // The exposition text. `now_s` is any monotonic clock in seconds (for the messages-per-second gauge:
  // the stream's message counter's change since the previous call, over the time between them).
  std::string Exposition(const StreamHub::Counters& stream, double uptime_s, double now_s);

  uint64_t requests() const;

 private:
  mutable std::mutex mutex_;
  std::array<uint64_t, kBuckets.size()> bucket_counts_{};  // per bucket (not cumulative)
  uint64_t count_ = 0;
  double sum_ = 0;
  std::map<int, uint64_t> by_status_;
  double last_scrape_s_ = -1;
  uint64_t last_messages_ = 0;
};

}  // namespace vitrine::server
