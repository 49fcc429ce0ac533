#pragma once
// One monotonic time base for the cell: int64 nanoseconds of steady_clock, or a virtual clock
// that the simulated robot controller advances one RSI cycle per answered packet (lockstep).
// Every time-based part of the cell reads an injected Clock. now_ns() is real-time safe.
#include <array>
#include <atomic>
#include <cstdint>
#include <ctime>
#include <mutex>
#include <string>

namespace cell {

/// Wall-clock time as text (for journals and screens, never for control): strftime `format`
/// in UTC or local time; the default is ISO 8601 UTC, e.g. 2026-12-20T14:22:12Z.
std::string wallTimeText(std::time_t t, bool utc = true, const char* format = "%Y-%m-%dT%H:%M:%SZ");
inline std::string utcNowText() { return wallTimeText(std::time(nullptr)); }

class Clock {
 public:
  virtual ~Clock() = default;
  virtual int64_t nowNs() const = 0;
  /// Sleep until `t_ns` on this clock. A virtual clock waits for others to advance it and
  /// returns early after 100 ms of real time if nobody does (time has stopped): callers that
  /// need the time to have come re-check nowNs().
  virtual void sleepUntilNs(int64_t t_ns) const = 0;
};

/// Real time: std::chrono::steady_clock.
class SteadyClock final : public Clock {
 public:
  int64_t nowNs() const override;
  void sleepUntilNs(int64_t t_ns) const override;
};

/// Virtual time, advanced explicitly (lockstep simulation and tests).
class ManualClock final : public Clock {
 public:
  explicit ManualClock(int64_t start_ns = 0) : now_(start_ns) {}
  int64_t nowNs() const override { return now_.load(std::memory_order_acquire); }
  void sleepUntilNs(int64_t t_ns) const override;
  void advanceNs(int64_t dt_ns) { now_.fetch_add(dt_ns, std::memory_order_acq_rel); }
  void setNs(int64_t t_ns) { now_.store(t_ns, std::memory_order_release); }
  /// Threads currently waiting in sleepUntilNs.
  int waiters() const;
  /// Lockstep: true when some thread waits in sleepUntilNs for a later time and none whose time
  /// has come is still waiting to wake. Time that only moves then costs computation nothing and
  /// leaves no thread behind, so a lockstep run does not depend on the machine's speed. The
  /// answer stays true until the caller advances (only the caller moves the clock).
  bool waitedFor() const;

 private:
  static constexpr int kMaxWaiters = 32;
  std::atomic<int64_t> now_;
  mutable std::mutex mutex_;  // the waiters' table; nowNs() never takes it
  mutable std::array<int64_t, kMaxWaiters> wake_at_{};
  mutable int n_waiters_ = 0;
};

/// The process-wide steady clock.
const Clock& steadyClock();

}  // namespace cell
