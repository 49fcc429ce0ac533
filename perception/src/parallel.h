#pragma once
// Private: split an index range over a few threads (the controller's small worker pool
// budget). Each chunk writes only its own slots, so results do not depend on the split.
#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

namespace cell::perception {

template <class F>
void parallelFor(std::size_t n, F&& body) {
  const std::size_t threads = std::clamp<std::size_t>(std::thread::hardware_concurrency(), 1, 4);
  if (n < 4096 || threads == 1) {
    body(std::size_t{0}, n);
    return;
  }
  std::vector<std::thread> pool;
  const std::size_t chunk = (n + threads - 1) / threads;
  for (std::size_t t = 1; t < threads; ++t) {
    const std::size_t b = t * chunk;
    const std::size_t e = std::min(n, b + chunk);
    if (b < e) pool.emplace_back([&body, b, e] { body(b, e); });
  }
  body(std::size_t{0}, std::min(n, chunk));
  for (auto& th : pool) th.join();
}

}  // namespace cell::perception
