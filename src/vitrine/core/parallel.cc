#include "vitrine/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace vitrine {

int ResolveThreadCount(int requested) {
  if (requested > 0) return requested;
  return std::max(1u, std::thread::hardware_concurrency());
}

void ParallelFor(int n, int threads, const std::function<void(int, int)>& fn, int min_chunk) {
  if (n <= 0) return;
  threads = std::min(ResolveThreadCount(threads), std::max(1, n / std::max(1, min_chunk)));
  if (threads <= 1) {
    fn(0, n);
    return;
  }
  // Several chunks per thread balance uneven work; chunks are claimed dynamically
  // but each chunk's range is fixed, so results stay deterministic.
  //
  // The caller waits for the chunks, not for the helper threads: on a busy machine a
  // helper may only get a CPU after the caller has done all the work, and joining it
  // would then add its whole scheduling delay. A helper that starts late finds nothing
  // left to claim and ends; it only touches the shared state below (kept alive by its
  // own reference), never `fn` or the caller's stack.
  struct State {
    std::atomic<int> next{0};
    int chunks = 0, n = 0;
    const std::function<void(int, int)>* fn = nullptr;
    std::mutex mutex;
    std::condition_variable all_done;
    int done = 0;  // guarded by mutex
    std::exception_ptr error;
  };
  auto state = std::make_shared<State>();
  state->chunks = std::min(n, threads * 4);
  state->n = n;
  state->fn = &fn;
  auto work = [](State& s) {
    for (;;) {
      const int c = s.next.fetch_add(1);
      if (c >= s.chunks) return;
      const int begin = static_cast<int>(static_cast<long long>(s.n) * c / s.chunks);
      const int end = static_cast<int>(static_cast<long long>(s.n) * (c + 1) / s.chunks);
      std::exception_ptr error;
      try {
        (*s.fn)(begin, end);
      } catch (...) {
        error = std::current_exception();
      }
      std::lock_guard lock(s.mutex);
      if (error && !s.error) s.error = error;
      if (++s.done == s.chunks) s.all_done.notify_all();
    }
  };
  for (int t = 1; t < threads; ++t) std::thread([state, work] { work(*state); }).detach();
  work(*state);
  std::unique_lock lock(state->mutex);
  state->all_done.wait(lock, [&] { return state->done == state->chunks; });
  if (state->error) std::rethrow_exception(state->error);
}

}  // namespace vitrine
