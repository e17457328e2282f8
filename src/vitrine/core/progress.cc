#include "vitrine/core/progress.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace vitrine {

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)), total_(total), start_(std::chrono::steady_clock::now()), last_print_(start_) {
  enabled_ = spdlog::should_log(spdlog::level::info) && total_ > 0;
  tty_ = isatty(fileno(stderr)) != 0;
}

Progress::~Progress() { Finish(); }

void Progress::Advance(std::size_t n) {
  done_.fetch_add(n);
  if (!enabled_) return;
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock()) return;  // another thread is printing; skip, never block workers
  Print(false);
}

void Progress::Finish() {
  std::lock_guard lock(mutex_);
  if (finished_) return;
  finished_ = true;
  if (enabled_) Print(true);
}

double Progress::EstimateSecondsLeft(std::size_t done, std::size_t total, double elapsed_s) {
  if (done == 0 || total == 0 || elapsed_s <= 0) return -1;
  if (done >= total) return 0;
  return elapsed_s / static_cast<double>(done) * static_cast<double>(total - done);
}

std::string Progress::FormatDuration(double seconds) {
  if (seconds < 0 || !std::isfinite(seconds)) return "?";
  auto s = static_cast<long>(std::lround(seconds));
  if (s < 60) return fmt::format("{}s", s);
  if (s < 3600) return fmt::format("{}m{:02d}s", s / 60, s % 60);
  return fmt::format("{}h{:02d}m", s / 3600, (s % 3600) / 60);
}

void Progress::Print(bool final_line) {
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const std::size_t done = std::min(done_.load(), total_);
  const double fraction = static_cast<double>(done) / static_cast<double>(total_);
  const int decile = static_cast<int>(fraction * 10);
  if (!final_line) {
    if (tty_ && now - last_print_ < std::chrono::milliseconds(100)) return;
    if (!tty_ && (decile == last_decile_ || done >= total_)) return;  // logs: one line per 10 %, final by Finish
  }
  last_print_ = now;
  last_decile_ = decile;
  constexpr int kWidth = 24;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(filled, '#');
  bar.resize(kWidth, '.');
  const std::string eta = final_line ? fmt::format("took {}", FormatDuration(elapsed))
                                     : fmt::format("ETA {}", FormatDuration(EstimateSecondsLeft(done, total_, elapsed)));
  const std::string line = fmt::format("{} [{}] {:3.0f}% {}/{} {}", label_, bar, fraction * 100, done, total_, eta);
  if (tty_) {
    std::fprintf(stderr, "\r%s\033[K%s", line.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

}  // namespace vitrine
