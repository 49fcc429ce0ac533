#pragma once
// Counting hooks for malloc/calloc/realloc and pthread_mutex_lock, for the proofs that the
// RSI real-time path allocates nothing and takes no lock. Link alloc_counter.cpp into a
// program (never into a library, never under a sanitizer) and bracket the measured window.
#include <cstdint>

namespace cell::bench {

void startCounting();
void stopCounting();
uint64_t allocations();
uint64_t mutexLocks();

}  // namespace cell::bench
