#include "vitrine/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace vitrine {
namespace {

// Helper threads kept between ParallelFor calls: a frame's pipeline makes many short
// parallel loops, and starting a thread per loop cost more than some of the loops.
// Workers only run posted tasks (each holds its own reference to the loop's state);
// the pool grows to the most helpers one loop asked for and is never destroyed (its
// parked workers end with the process), so no exit-time ordering can bite.
class WorkerPool {
 public:
  static WorkerPool& Instance() {
    static WorkerPool* pool = new WorkerPool;
    return *pool;
  }

  void Post(int count, const std::function<void()>& task) {
    {
      std::lock_guard lock(mutex_);
      for (int i = 0; i < count; ++i) tasks_.push_back(task);
      for (int w = workers_; w < count; ++w, ++workers_) std::thread([this] { Work(); }).detach();
    }
    if (count == 1) {
      wake_.notify_one();
    } else {
      wake_.notify_all();
    }
  }

 private:
  void Work() {
    std::unique_lock lock(mutex_);
    for (;;) {
      wake_.wait(lock, [this] { return !tasks_.empty(); });
      std::function<void()> task = std::move(tasks_.front());
      tasks_.pop_front();
      lock.unlock();
      task();
      lock.lock();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> tasks_;  // guarded by mutex_
  int workers_ = 0;                          // guarded by mutex_
};

}  // namespace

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
  // The caller waits for the chunks, not for the helpers: on a busy machine a helper
  // may only get a CPU after the caller has done all the work, and waiting for it would
  // then add its whole scheduling delay. A helper that starts late finds nothing left
  // to claim; it only touches the shared state below (kept alive by its own
  // reference), never `fn` or the caller's stack. Nested loops cannot deadlock: every
  // caller works through its own chunks itself.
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
  state->chunks = std::min(n, threads * 8);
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
  WorkerPool::Instance().Post(threads - 1, [state, work] { work(*state); });
  work(*state);
  std::unique_lock lock(state->mutex);
  state->all_done.wait(lock, [&] { return state->done == state->chunks; });
  if (state->error) std::rethrow_exception(state->error);
}

}  // namespace vitrine
