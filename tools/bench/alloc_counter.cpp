#include "bench/alloc_counter.h"

#include <dlfcn.h>
#include <pthread.h>

#include <atomic>
#include <cstddef>

namespace {
std::atomic<bool> g_counting{false};
std::atomic<uint64_t> g_allocs{0};
std::atomic<uint64_t> g_locks{0};
}  // namespace

#if CELL_BENCH_HOOKS
extern "C" void* __libc_malloc(size_t);
extern "C" void* __libc_calloc(size_t, size_t);
extern "C" void* __libc_realloc(void*, size_t);

namespace {
using LockFn = int (*)(pthread_mutex_t*);
LockFn realLock() {
  static LockFn fn = reinterpret_cast<LockFn>(dlsym(RTLD_NEXT, "pthread_mutex_lock"));
  return fn;
}
inline void count(std::atomic<uint64_t>& c) {
  if (g_counting.load(std::memory_order_relaxed)) c.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

extern "C" void* malloc(size_t n) {
  count(g_allocs);
  return __libc_malloc(n);
}
extern "C" void* calloc(size_t a, size_t b) {
  count(g_allocs);
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, size_t n) {
  count(g_allocs);
  return __libc_realloc(p, n);
}
extern "C" int pthread_mutex_lock(pthread_mutex_t* m) {
  count(g_locks);
  return realLock()(m);
}
#endif

namespace cell::bench {
void startCounting() {
#if CELL_BENCH_HOOKS
  realLock();  // resolved before the window: dlsym may allocate
#endif
  g_allocs.store(0);
  g_locks.store(0);
  g_counting.store(hooked());
}
void stopCounting() { g_counting.store(false); }
uint64_t allocations() { return g_allocs.load(); }
uint64_t mutexLocks() { return g_locks.load(); }
}  // namespace cell::bench
