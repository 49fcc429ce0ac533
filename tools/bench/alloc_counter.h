#pragma once
// Counting hooks for malloc/calloc/realloc and pthread_mutex_lock, for the proofs that the
// RSI real-time path allocates nothing and takes no lock. Link alloc_counter.cpp into a
// program (never into a library) and bracket the measured window. Under a sanitizer, which owns
// malloc, there are no hooks and nothing is counted (hooked() is false).
#include <cstdint>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define CELL_BENCH_HOOKS 0
#else
#define CELL_BENCH_HOOKS 1
#endif

namespace cell::bench {

/// Whether allocations and locks are counted in this build.
constexpr bool hooked() { return CELL_BENCH_HOOKS != 0; }

void startCounting();
void stopCounting();
uint64_t allocations();
uint64_t mutexLocks();

}  // namespace cell::bench
