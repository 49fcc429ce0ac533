#pragma once
// The simulated robot controller (a mock KRC): the clock and the client of the RSI link, as a
// real KUKA controller is. Every cycle it sends one <Rob> with RIst/RSol, Delay, the vacuum
// sensor and an IPOC to the endpoint, waits for the <Sen> answer until the cycle's deadline,
// applies the correction (absolute, relative to the pose latched at RSI start) with a speed
// limit, and counts consecutive late answers in Delay; after `timeout_packets` of them it
// stops like RSITimeout. Cycles run from absolute deadlines (real time) or in lockstep, where
// each answered cycle advances a virtual clock by one period.
//
// In axis mode (rsi.mode axis) the arm is simulated in joint space: the home flange pose is
// solved with the configured kinematics, every <Rob> carries AIPos (actual joints), ASPos
// (commanded joints) and RIst/RSol computed from them by forward kinematics, and the
// AK/AKorr answer is an absolute joint correction relative to the axis positions at start.
#include <atomic>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/clock.h"
#include "common/geometry.h"
#include "common/pi_mutex.h"
#include "kuka_rsi/config.h"
#include "kuka_rsi/kinematics.h"

namespace cell::rsi {

enum class SimRobotStop { Running, NotStarted, RsiTimeout, StopRequested, CorrectionLimit, Shutdown };
const char* toString(SimRobotStop s);

struct SimRobotStats {
  uint64_t cycles = 0;
  uint64_t answers = 0;
  uint64_t late = 0;            ///< cycles without an on-time answer with the right IPOC
  uint64_t wrong_ipoc = 0;
  uint64_t corrections_missing = 0;  ///< answers without the expected correction element
  int64_t max_reply_ns = 0;
  /// Packets this simulator itself sent later than its schedule by more than half a cycle (it
  /// was not scheduled in time): their answer window is still a whole cycle from the send.
  uint64_t late_sends = 0;
  int64_t max_send_delay_ns = 0;
  std::vector<int64_t> reply_ns;  ///< per cycle (only when recording is on)
};

class SimRobotController {
 public:
  /// vacuum(on, T_B_E) is called when the vacuum output changes; it returns the vacuum
  /// sensor state (a part is held). The cell wires it to the simulated grasp.
  using VacuumFn = std::function<bool(bool on, const Pose& T_B_E)>;
  /// Called with the arm's actual flange pose (T_B_E) each cycle it moves (simulated cells
  /// watch the arm's whole path with it: the tool and a held part against the walls).
  using MotionFn = std::function<void(const Pose& T_B_E)>;

  /// `virtual_clock`: non-null for lockstep (advanced one period per cycle). Throws
  /// std::runtime_error when, in axis mode, the home pose has no IK solution.
  SimRobotController(const SimRobotConfig& cfg, const RsiConfig& tags, ManualClock* virtual_clock);
  ~SimRobotController();

  void setVacuumFn(VacuumFn f) { vacuum_fn_ = std::move(f); }
  void setMotionFn(MotionFn f) { motion_fn_ = std::move(f); }
  void setRecordLatency(bool on) { record_ = on; }
  /// Start sending; `max_cycles` > 0 ends the run by itself after that many cycles.
  void start(uint64_t max_cycles = 0);
  void shutdown();
  void join();
  /// A glitch on the wire: send nothing for `ms` (real time, or in lockstep simulated time,
  /// which moves on while the cell waits), then carry on (cycle, IPOC and arm where they
  /// were), as a robot whose cable was out for a moment.
  void silenceFor(int ms);

  SimRobotStop stopReason() const { return stop_.load(); }
  bool running() const { return stop_.load() == SimRobotStop::Running; }
  /// Flange pose (actual, T_B_E) at time t on the cell clock, interpolated from history.
  Pose flangeAt(int64_t t_ns) const;
  Pose flangeNow() const;
  SimRobotStats stats() const;
  uint64_t cycles() const { return cycles_.load(); }
  /// Axis mode: actual joints (deg).
  Joints jointsNow() const;

  /// Replay captured <Rob> packets (one per line) with their period instead of generating
  /// them; the answers are collected but not integrated.
  void setReplay(std::vector<std::string> packets) { replay_ = std::move(packets); }

 private:
  void run(uint64_t max_cycles);
  std::string makeRob(uint64_t ipoc, int delay) const;

  SimRobotConfig cfg_;
  RsiConfig tags_;
  ManualClock* vclock_;
  const Clock& clock_;
  VacuumFn vacuum_fn_;
  MotionFn motion_fn_;
  bool record_ = false;
  std::vector<std::string> replay_;
  std::thread thread_;
  std::atomic<SimRobotStop> stop_{SimRobotStop::NotStarted};
  std::atomic<bool> shutdown_{false};
  std::atomic<int64_t> silent_until_ns_{0};
  std::atomic<uint64_t> cycles_{0};
  int fd_ = -1;
  bool axis_ = false;
  Kinematics kin_;
  // State of the simulated arm, guarded by mutex_ (this is the simulator, not the RT path).
  mutable PiMutex mutex_;
  std::array<double, 6> start_{};
  std::array<double, 6> actual_{};
  std::array<double, 6> commanded_{};
  Joints start_j_{}, actual_j_{}, commanded_j_{};  // axis mode
  bool vacuum_out_ = false;
  bool vacuum_sensor_ = false;
  std::vector<StampedPose> history_;
  SimRobotStats stats_;
};

}  // namespace cell::rsi
