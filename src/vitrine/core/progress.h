#pragma once
// Progress reporting for long commands: a bar with rate and ETA on stderr.
// Shown only when the log level is info or more verbose (so --quiet hides it)
// and stderr is a terminal, or when forced (e.g. for CI logs: one line per 10 %).
#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace vitrine {

class Progress {
 public:
  Progress(std::string label, std::size_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Thread-safe: may be called from worker threads.
  void Advance(std::size_t n = 1);
  // Prints the final line (also done by the destructor).
  void Finish();

  std::size_t done() const { return done_.load(); }
  std::size_t total() const { return total_; }

  // Seconds left, from the mean rate so far; negative when unknown.
  static double EstimateSecondsLeft(std::size_t done, std::size_t total, double elapsed_s);
  static std::string FormatDuration(double seconds);

 private:
  void Print(bool final_line);

  std::string label_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_print_;
  int last_decile_ = -1;
  bool enabled_ = false;
  bool tty_ = false;
  bool finished_ = false;
  std::mutex mutex_;
};

}  // namespace vitrine
