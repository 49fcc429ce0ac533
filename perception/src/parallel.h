#pragma once
// Private: split an index range over a few threads (the controller's small worker pool
// budget). Each chunk writes only its own slots, so results do not depend on the split.
#include <algorithm>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace cell::perception {

/// How many chunks parallelChunks splits n items into (1 for small inputs).
inline std::size_t chunkCount(std::size_t n) {
  const std::size_t threads = std::clamp<std::size_t>(std::thread::hardware_concurrency(), 1, 4);
  return n < 4096 ? 1 : threads;
}

/// body(t) for t in [0, tasks), task 0 on the calling thread, each other task on its own thread.
template <class F>
void runTasks(std::size_t tasks, F&& body) {
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < tasks; ++t) pool.emplace_back([&body, t] { body(t); });
  if (tasks > 0) body(std::size_t{0});
  for (auto& th : pool) th.join();
}

/// body(chunk, begin, end) for chunkCount(n) contiguous chunks, chunk 0 on the calling thread.
template <class F>
void parallelChunks(std::size_t n, F&& body) {
  const std::size_t chunks = chunkCount(n);
  const std::size_t size = (n + chunks - 1) / chunks;
  runTasks(chunks, [&](std::size_t t) { body(t, std::min(n, t * size), std::min(n, t * size + size)); });
}

template <class F>
void parallelFor(std::size_t n, F&& body) {
  parallelChunks(n, [&body](std::size_t, std::size_t b, std::size_t e) { body(b, e); });
}

/// body(i) for i in [0, n), interleaved over a few threads (for items of uneven cost: patches,
/// faces); each item must write only its own slots. An exception from any item is raised on
/// the calling thread once every thread has ended.
template <class F>
void parallelEach(std::size_t n, std::size_t min_parallel, F&& body) {
  const std::size_t tasks = n < min_parallel ? 1 : std::clamp<std::size_t>(std::thread::hardware_concurrency(), 1, 4);
  std::vector<std::exception_ptr> failed(tasks);
  runTasks(tasks, [&](std::size_t t) {
    try {
      for (std::size_t i = t; i < n; i += tasks) body(i);
    } catch (...) {
      failed[t] = std::current_exception();
    }
  });
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
}

}  // namespace cell::perception
