#include "common/clock.h"

#include <chrono>
#include <ctime>
#include <thread>

namespace cell {

std::string wallTimeText(std::time_t t, bool utc, const char* format) {
  std::tm tm{};
  if (utc) gmtime_r(&t, &tm);
  else localtime_r(&t, &tm);
  char b[64];
  const std::size_t n = std::strftime(b, sizeof b, format, &tm);
  return std::string(b, n);
}

int64_t SteadyClock::nowNs() const {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void SteadyClock::sleepUntilNs(int64_t t_ns) const {
  std::this_thread::sleep_until(std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t_ns)));
}

void ManualClock::sleepUntilNs(int64_t t_ns) const {
  int slot = -1;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (nowNs() >= t_ns) return;
    if (n_waiters_ < kMaxWaiters) {
      slot = n_waiters_++;
      wake_at_[static_cast<std::size_t>(slot)] = t_ns;
    }
  }
  // Another thread advances virtual time; yield briefly so that it can.
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::milliseconds(100);
  while (nowNs() < t_ns && std::chrono::steady_clock::now() < give_up) std::this_thread::sleep_for(std::chrono::microseconds(20));
  if (slot < 0) return;
  std::lock_guard<std::mutex> lock(mutex_);
  for (int i = 0; i < n_waiters_; ++i) {
    if (wake_at_[static_cast<std::size_t>(i)] == t_ns) {
      wake_at_[static_cast<std::size_t>(i)] = wake_at_[static_cast<std::size_t>(n_waiters_ - 1)];
      --n_waiters_;
      break;
    }
  }
}

int ManualClock::waiters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return n_waiters_;
}

bool ManualClock::waitedFor() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (n_waiters_ == 0) return false;
  const int64_t now = nowNs();
  for (int i = 0; i < n_waiters_; ++i)
    if (wake_at_[static_cast<std::size_t>(i)] <= now) return false;
  return true;
}

const Clock& steadyClock() {
  static const SteadyClock clock;
  return clock;
}

}  // namespace cell
