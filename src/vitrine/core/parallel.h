#pragma once
// Deterministic data-parallel loops: [0, n) is cut into fixed chunks that do not
// depend on timing, so per-chunk results combined in chunk order are identical
// for any thread count.
#include <functional>

namespace vitrine {

// Number of worker threads to use for `requested` (<= 0: hardware concurrency).
int ResolveThreadCount(int requested);

// Calls fn(begin, end) on disjoint ranges covering [0, n) using up to `threads`
// threads (the caller's thread included). Exceptions from fn are rethrown (first one).
void ParallelFor(int n, int threads, const std::function<void(int begin, int end)>& fn, int min_chunk = 1);

}  // namespace vitrine
