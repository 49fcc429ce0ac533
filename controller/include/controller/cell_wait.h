#pragma once
// Every wait of the controller goes through one CellWait: it sleeps on the cell clock (virtual
// time in lockstep, where sleeping is what lets the robot's cycles run), stamps the heartbeat
// that the systemd watchdog is fed by, and notices a clock that has stopped.
#include <atomic>
#include <cstdint>
#include <stdexcept>

#include "common/clock.h"

namespace cell {

/// The cell clock did not move for CellWait::kClockStoppedS of real time while the controller
/// waited on it (lockstep with nobody advancing virtual time).
struct ClockStopped : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class CellWait {
 public:
  static constexpr double kClockStoppedS = 10.0;
  explicit CellWait(const Clock& clock, double clock_stopped_s = kClockStoppedS)
      : clock_(clock), clock_stopped_s_(clock_stopped_s) {
    beat();
  }
  int64_t nowNs() const { return clock_.nowNs(); }
  const Clock& clock() const { return clock_; }
  /// Sleep `ms` on the cell clock (shorter when the clock gives up early); beats. Throws
  /// ClockStopped when the clock has not moved for clock_stopped_s of real time.
  void sleepMs(double ms);
  /// A sign of life of the state machine (each step, each wait).
  void beat() { heartbeat_ns_.store(steadyClock().nowNs(), std::memory_order_release); }
  /// Steady-clock time of the last beat (any thread).
  int64_t heartbeatNs() const { return heartbeat_ns_.load(std::memory_order_acquire); }

 private:
  const Clock& clock_;
  std::atomic<int64_t> heartbeat_ns_{0};
  double clock_stopped_s_;
  int64_t still_since_ns_ = -1;  ///< steady clock: since when the cell clock has not moved
};

}  // namespace cell
