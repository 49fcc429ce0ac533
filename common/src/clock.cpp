#include "common/clock.h"

#include <chrono>
#include <thread>

namespace cell {

int64_t SteadyClock::nowNs() const {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void SteadyClock::sleepUntilNs(int64_t t_ns) const {
  std::this_thread::sleep_until(std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t_ns)));
}

void ManualClock::sleepUntilNs(int64_t t_ns) const {
  if (nowNs() >= t_ns) return;
  // Another thread advances virtual time; yield briefly so that it can.
  waiters_.fetch_add(1, std::memory_order_acq_rel);
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::milliseconds(100);
  while (nowNs() < t_ns && std::chrono::steady_clock::now() < give_up) std::this_thread::sleep_for(std::chrono::microseconds(20));
  waiters_.fetch_sub(1, std::memory_order_acq_rel);
}

const Clock& steadyClock() {
  static const SteadyClock clock;
  return clock;
}

}  // namespace cell
