#pragma once
// The daemon around the state machine (cell-controller's main): stop signals, the systemd
// notifications and the watchdog feeder, the status the control socket reports, the summary.
#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

namespace cell {

struct CellStats;
struct TimeBook;
class CellRig;

/// SIGTERM and SIGINT set `stop` (and remember the signal); SIGPIPE is ignored.
void installStopSignals(std::atomic<bool>& stop, std::atomic<int>& signal_seen);

/// The only thread that sends WATCHDOG=1, and only while the state machine shows a recent
/// heartbeat (within 3/4 of the interval) and is healthy: a hung state stops the pings and
/// systemd restarts the daemon. Also sends STOPPING=1 once a stop is requested, and calls
/// `tick` every 50 ms (telemetry that is not tied to a transition).
class WatchdogFeeder {
 public:
  struct Hooks {
    std::function<int64_t()> heartbeat_ns;  ///< steady clock of the last sign of life
    std::function<bool()> healthy;          ///< false: no more pings (a fault)
    std::function<bool()> stopping;         ///< a stop was requested
    std::function<void()> tick;             ///< optional
  };
  /// interval_us: WATCHDOG_USEC (0: the watchdog is off, only STOPPING=1 and tick).
  WatchdogFeeder(uint64_t interval_us, Hooks hooks);
  ~WatchdogFeeder();
  void start();
  void stop();
  uint64_t pings() const { return pings_.load(); }
  /// One look (the thread's, every 50 ms; tests call it with their own times): STOPPING=1
  /// once; WATCHDOG=1 when the heartbeat is fresh, the cell healthy and the last ping at least
  /// half an interval ago. True when it pinged.
  bool check(int64_t now_ns);
  /// The interval systemd asked for (sd_watchdog_enabled), 0 when off.
  static uint64_t intervalFromEnvironment();

 private:
  void run();
  uint64_t interval_us_;
  Hooks hooks_;
  std::atomic<bool> done_{false};
  std::atomic<uint64_t> pings_{0};
  int64_t last_ping_ns_ = 0;
  bool stopping_sent_ = false;
  std::thread thread_;
};

/// What `cellctl status` shows: updated by the controller's observer, read by the control
/// socket's thread.
/// A fault as the operator needs it: the cause, then what to check next (and the gripper,
/// when a part may hang on it).
std::string faultAdvice(const std::string& fault, bool part_on_gripper);

class StatusBoard {
 public:
  explicit StatusBoard(int objects_total);
  void set(const std::string& key, nlohmann::json value);
  nlohmann::json snapshot() const;

 private:
  mutable std::mutex mutex_;
  nlohmann::json status_;
};

/// Where the run's time went per pick and how close to the motion floor it ran (bench-cell and
/// the run summary's "cycle"): cycle_efficiency = floor / run time; seconds_per_pick by
/// motion, settle, vacuum, camera, perception, planning, scans, retries and other.
nlohmann::json cycleJson(const TimeBook& t, double run_s, uint64_t picked);

/// The run summary (--summary, the last line printed): the controller's counters, the RSI
/// link's, the telemetry's and what the rig knows (objects left, collisions).
nlohmann::json runSummary(const CellStats& st, const std::string& final_state, CellRig& rig, double sim_s, double wall_s,
                          uint64_t telemetry_sent, uint64_t telemetry_dropped);

}  // namespace cell
