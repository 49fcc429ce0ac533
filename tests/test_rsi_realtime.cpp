// Proof that the RSI real-time path allocates nothing and takes no lock after start: malloc,
// calloc, realloc and pthread_mutex_lock are counted by hooks in this test binary while a
// scripted robot drives the endpoint through motion, IO and stop commands.
#include <catch2/catch.hpp>
#include <dlfcn.h>
#include <pthread.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <thread>
#include <vector>

#include "kuka_rsi/rsi_endpoint.h"
#include "rsi_peer.h"

extern "C" void* __libc_malloc(size_t);
extern "C" void* __libc_calloc(size_t, size_t);
extern "C" void* __libc_realloc(void*, size_t);

namespace {
std::atomic<bool> g_counting{false};
std::atomic<uint64_t> g_allocs{0};
std::atomic<uint64_t> g_locks{0};
using LockFn = int (*)(pthread_mutex_t*);
LockFn realLock() {
  static LockFn fn = reinterpret_cast<LockFn>(dlsym(RTLD_NEXT, "pthread_mutex_lock"));
  return fn;
}
}  // namespace

extern "C" void* malloc(size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
extern "C" void* calloc(size_t a, size_t b) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
extern "C" int pthread_mutex_lock(pthread_mutex_t* m) {
  if (g_counting.load(std::memory_order_relaxed)) g_locks.fetch_add(1, std::memory_order_relaxed);
  return realLock()(m);
}

TEST_CASE("The RSI thread allocates nothing and takes no lock after start") {
  realLock();  // resolve before counting
  cell::RsiConfig c;
  c.listen_port = 0;
  c.lock_memory = false;
  c.rt_priority = 0;
  cell::rsi::RsiEndpoint ep(c, cell::steadyClock());
  ep.start();
  cell::test::RsiPeer peer(ep.port());
  // Every packet is prepared before counting; the peer then only sends and receives.
  std::vector<std::string> packets;
  for (unsigned long long i = 0; i < 2000; ++i) packets.push_back(cell::test::RsiPeer::rob(1000 + 4 * i, 500.0 + 0.01 * static_cast<double>(i % 100), static_cast<int>(i % 3)));
  packets.push_back("<Rob><IPOC>1</IPOC><Broken");  // a malformed packet on the way
  char buf[2048];
  for (int i = 0; i < 50; ++i) {  // warm-up: first packets, start pose latched
    peer.send(packets[static_cast<std::size_t>(i)]);
    peer.recv(buf, sizeof buf, 100);
  }
  const cell::Pose targets[2] = {cell::poseFromKuka({520, 10, 690, 5, 0, 178}), cell::poseFromKuka({500, 0, 700, 0, 0, 180})};
  const uint64_t id = ep.sendTrajectory(targets, 2);  // built before counting (non-RT side)
  REQUIRE(id != 0);
  ep.setVacuum(true);
  std::size_t answered = 0;
  g_allocs.store(0);
  g_locks.store(0);
  g_counting.store(true);
  for (std::size_t i = 50; i < packets.size(); ++i) {
    if (i == 1500) ep.hold();
    if (i == 1800) ep.requestStop();
    peer.send(packets[i]);
    answered += peer.recv(buf, sizeof buf, 100) > 0 ? 1 : 0;
  }
  g_counting.store(false);
  const uint64_t allocs = g_allocs.load();
  const uint64_t locks = g_locks.load();
  CHECK(allocs == 0);
  CHECK(locks == 0);
  // The malformed packet is answered too: its IPOC was read before the break.
  CHECK(answered == packets.size() - 50);
  for (int i = 0; i < 100 && ep.health().parse_errors == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  CHECK(ep.health().parse_errors == 1);
  CHECK(ep.state().stopping);
}
