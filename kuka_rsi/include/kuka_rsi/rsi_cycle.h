#pragma once
// One RSI cycle as a pure function: a parsed <Rob> frame, the cycle state, the trajectory on
// offer and the requests of this cycle in; the <Sen> answer and the new state out. No sockets,
// threads, clocks, locks, logging or allocation; bounded time (no loop depends on a value the
// robot sent). The threaded endpoint, its standby and cover call it; the property test and the
// cycle fuzzer drive it directly.
//
// Units are the wire's: mm and deg (Cartesian), deg (axis); one cycle is the time unit of every
// per-cycle limit ("step" = velocity x cycle, "acceleration" = change of the step per cycle).
//
// What it guarantees on every call (tests/test_rsi_cycle.cpp, tests/fuzz/fuzz_rsi_cycle.cpp):
// - a frame that carries an IPOC gets exactly one answer echoing it; its numbers are finite;
// - the step limit is applied last: no correction differs from the previous one by more than
//   max_step_mm / max_step_deg (Cartesian) or max_axis_step_deg (axis), the first cycle of a
//   session included (its correction is 0);
// - the commanded flange stays inside the workspace box and the commanded joints inside their
//   limits; a session that started outside never steps further out;
// - a hold, a stop and every refusal decelerate the flange along its path within the
//   acceleration and jerk limits (per cycle; in axis mode the joints follow by IK); only a lost
//   link (the endpoint's business) stops at once;
// - a robot value that is not finite or not physically possible is not used: the packet is
//   answered with the hold ramp, counted (bad_values), and `bad_packets_to_stop` of them in a
//   row end the session with a stop.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "kuka_rsi/config.h"
#include "kuka_rsi/kinematics.h"
#include "kuka_rsi/rsi_message.h"
#include "kuka_rsi/trajectory.h"

namespace cell::rsi {

using Vec6 = std::array<double, 6>;

/// Why the session holds, or why the last motion failed. Reported in EndpointState.
enum class HoldReason : uint8_t {
  None,
  Requested,          ///< hold() or requestStop() from the controller
  BadValues,          ///< the robot sent non-finite or impossible numbers (several in a row: stop)
  StartOutside,       ///< the session started with the flange outside the workspace or a joint outside its limits
  WorkspaceLimit,     ///< the motion would have left the workspace box
  JointLimit,         ///< the motion would have left a joint's limits
  Unreachable,        ///< axis mode: a pose on the path has no IK solution
  StartMismatch,      ///< the trajectory does not start where the arm is commanded (or the arm was still moving)
  NoStartPose,        ///< no valid start pose latched yet
};
const char* toString(HoldReason r);
/// One sentence for a person: what happened and what to do.
const char* describe(HoldReason r);

/// The configured limits in the cycle's units, computed once (RsiConfig::validate() has run).
struct CycleLimits {
  double step_mm = 0, step_deg = 0, axis_step_deg = 0;  ///< per cycle
  double acc_mm = 0, acc_deg = 0;    ///< change of the step per cycle
  double jerk_mm = 0, jerk_deg = 0;  ///< change of that per cycle
  std::array<double, 3> box_min_mm{}, box_max_mm{};
  Vec6 joint_min_deg{}, joint_max_deg{};
  double max_position_mm = 0;  ///< |XYZ| beyond this is no pose the arm (and a tool) can have
  double max_angle_deg = 1080;  ///< |A|, |B|, |C| beyond this: not a real orientation
  Vec6 joint_sane_min_deg{}, joint_sane_max_deg{};  ///< a joint beyond this is not a real value
  int bad_packets_to_stop = 3;
  double cycle_s = 0.004;
  static CycleLimits from(const RsiConfig& cfg);
};

/// What moves: the correction sent, the flange pose it commands and that pose's first two
/// differences (the ramps decelerate the flange, in both modes).
struct MotionState {
  Vec6 corr{};      ///< the correction sent last (relative to the start pose or joints)
  Vec6 vel{};       ///< commanded minus the one before: the flange's step of the last cycle, mm / deg
  Vec6 acc{};       ///< vel minus the one before
  Vec6 commanded{};         ///< start + corr as a Cartesian pose, mm / deg
  Vec6 joints_commanded{};  ///< axis mode: joints_start + corr
  const Trajectory* active = nullptr;  ///< followed while not ramping
  uint64_t traj_cycles = 0;  ///< cycles since `active` started: its time is traj_cycles * cycle_s
  uint64_t trajectory_id = 0;
  bool trajectory_done = false;
  bool trajectory_failed = false;  ///< refused or ended short of its target (reason in `failure`)
  HoldReason failure = HoldReason::None;
  bool ramping = false;    ///< decelerating to rest (hold, stop, refusal, bad values)
  bool stop_pending = false;  ///< send Stop=1 once at rest
  bool stopping = false;      ///< Stop=1 is being sent
};

/// Counters of the cycle function (the endpoint adds those of the socket).
struct CycleCounters {
  uint64_t parse_errors = 0;
  uint64_t bad_values = 0;        ///< packets with a non-finite or impossible number (not used, held)
  uint64_t late_seen = 0;         ///< packets whose Delay > 0
  int64_t max_delay = 0;
  uint64_t ipoc_gaps = 0;         ///< IPOC did not advance by the usual step
  uint64_t duplicates = 0;        ///< the last packet again (same IPOC): its answer sent again, nothing recomputed
  uint64_t missing_rist = 0;      ///< packets without RIst (held position)
  uint64_t missing_axis = 0;      ///< axis mode: packets without AIPos/ASPos (held position)
  uint64_t ik_failures = 0;       ///< axis mode: trajectories ended for an unreachable pose
  uint64_t clamped_joint_limits = 0;  ///< motions ended at a joint limit
  uint64_t clamped_steps = 0;     ///< corrections limited by the step clamp
  uint64_t clamped_workspace = 0;     ///< motions ended at the workspace box
  uint64_t refused_trajectories = 0;  ///< taken from the mailbox but not started (StartMismatch, start outside, ...)
  std::array<uint64_t, kParseResultCount> parse_result{};
};

/// Everything the cycle owns. Plain data: copyable, no pointers but the active trajectory.
struct CycleState {
  bool have_start = false;
  bool outside_limits = false;  ///< the session started outside the box or the joint limits
  HoldReason hold_reason = HoldReason::None;  ///< why the session holds now (None: it does not)
  Vec6 start{};          ///< pose latched at RSI start, mm / deg
  Vec6 joints_start{};   ///< axis mode: ASPos (else AIPos) at RSI start
  Vec6 actual{};         ///< last valid RIst (axis mode without RIst: forward kinematics)
  Vec6 joints_actual{};
  bool vacuum_sensor = false;
  uint64_t last_ipoc = 0;
  int64_t ipoc_step = 0;
  int bad_run = 0;       ///< consecutive packets with bad values or parse errors
  MotionState m;
  CycleCounters n;
  std::size_t tx_len = 0;  ///< the last answer in tx (0: none this session)
  char tx[1024] = {};
};

/// The requests of this cycle, read by the caller from its atomics and mailbox.
struct CycleRequests {
  const Trajectory* offered = nullptr;  ///< a trajectory newly taken from the mailbox
  bool hold = false;
  bool stop = false;
  bool vacuum = false;
};

/// What the caller does with the cycle.
struct CycleResult {
  std::size_t len = 0;        ///< answer bytes in state.tx (0: the frame had no IPOC, nothing to send)
  bool duplicate = false;     ///< the answer is the previous one again (same IPOC)
  bool fresh = false;         ///< a new cycle was computed (not a duplicate, not unanswerable)
  bool pose_valid = false;    ///< state.actual is a new valid pose sample
  bool release_trajectory = false;  ///< the active trajectory was dropped: clear the mailbox's active slot
};

class RsiCycle {
 public:
  /// `kin` must outlive this object. Throws ConfigError from cfg.validate().
  RsiCycle(const RsiConfig& cfg, const Kinematics& kin);

  /// Start a new RSI session (the link came up): the next valid pose is latched as the start.
  static void newSession(CycleState& s) noexcept;

  /// One cycle. Real-time safe; never throws; time bounded by the kinematics' fixed work.
  CycleResult step(CycleState& s, ParseResult parse, const RobFrame& f, const CycleRequests& req) const noexcept;

  const CycleLimits& limits() const { return lim_; }
  /// The limits a trajectory is built with: the configured ones, the peak speeds lowered so
  /// that no cycle's step reaches the step limit (the clamp is a guard, not a way of moving: a
  /// clamped command lags its trajectory and would end it with a jump); `max_velocity_mps` > 0
  /// lowers the peak speed further.
  MotionLimits trajectoryLimits(double max_velocity_mps = 0) const;
  bool axisMode() const { return schema_.axis; }
  const SenSchema& senSchema() const { return schema_; }
  /// What the robot's packets are parsed with (the configured digital-input tag).
  const RobSchema& robSchema() const { return rob_schema_; }

  /// The frame's numbers are all finite and physically possible (RIst, RSol, AIPos, ASPos).
  bool plausible(const RobFrame& f) const noexcept;
  /// Distance (mm) of a flange position outside the workspace box (0 inside).
  double boxExcess(const double* xyz_mm) const noexcept;
  /// Sum of the joints' excess over their limits (deg; 0 inside).
  double jointExcess(const Vec6& q) const noexcept;

 private:
  void latchStart(CycleState& s, const RobFrame& f) const noexcept;
  void takeTrajectory(CycleState& s, const Trajectory* t, bool had_start, CycleResult& r) const noexcept;
  void endMotion(CycleState& s, HoldReason why, bool failed, CycleResult& r) const noexcept;
  /// The next correction while following the active trajectory; false: the motion must end (why).
  bool follow(CycleState& s, Vec6& next, HoldReason& why) const noexcept;
  /// The next correction of a ramp to rest; false in axis mode when the ramp's pose has no IK
  /// solution (then next is the current correction).
  bool ramp(const CycleState& s, Vec6& next) const noexcept;
  /// The step limit, last: next moves from prev by at most the limits. True when it cut.
  bool clampStep(const Vec6& prev, Vec6& next) const noexcept;
  /// Why the correction `next` would take the arm further outside the box or a joint limit
  /// than it is now (None: it does not); `pose` gets the flange pose it commands.
  HoldReason limitCrossed(const CycleState& s, const Vec6& next, Vec6& pose) const noexcept;
  static void countLimit(CycleState& s, HoldReason why) noexcept;
  // The stages of step(), in order.
  bool answerAgain(CycleState& s, uint64_t ipoc, const CycleRequests& req) const noexcept;
  bool readRobot(CycleState& s, bool parsed, const RobFrame& f, CycleResult& r) const noexcept;
  void applyRequests(CycleState& s, bool sane, bool had_start, const CycleRequests& req, CycleResult& r) const noexcept;
  Vec6 nextCorrection(CycleState& s, CycleResult& r) const noexcept;
  void commit(CycleState& s, Vec6 next, CycleResult& r) const noexcept;
  Vec6 commandedPose(const CycleState& s, const Vec6& corr) const noexcept;

  CycleLimits lim_;
  MotionLimits motion_;
  SenSchema schema_;
  RobSchema rob_schema_;
  const Kinematics& kin_;
  unsigned digin_bit_ = 0;
};

/// Axis mode, before a trajectory is handed over (not real-time: it builds the reason): the
/// nearest-branch IK chain along `t` from `from` exists, within the joint limits, without a
/// branch change. False with `why` otherwise; `max_rate_dps` (optional) gets the fastest joint
/// speed along the path.
bool axisPathReachable(const Kinematics& kin, const Trajectory& t, const Joints& from, std::string& why,
                       double* max_rate_dps = nullptr);

/// The limits an endpoint with `cfg` builds trajectories with (RsiCycle::trajectoryLimits):
/// the controller plans and checks the same path the robot will follow.
MotionLimits trajectoryLimits(const RsiConfig& cfg, double max_velocity_mps = 0);

/// The same motion slower by `f` (0 < f <= 1): every velocity times f, acceleration f^2, jerk
/// f^3, so a trajectory built with them takes exactly 1/f as long along the same path.
MotionLimits slowedBy(const MotionLimits& l, double f);

/// Axis mode: the factor that brings a path whose fastest joint moves at `max_rate_dps` below
/// 90 % of the joint step limit (1 when it is below already).
double axisSlowdown(const RsiConfig& cfg, double max_rate_dps);

/// KUKA X Y Z A B C (mm, deg) of a pose with A, B, C brought within 180 deg of `ref`
/// (arithmetic, no loop: any finite input in bounded time; non-finite values pass through).
Vec6 xyzabcNear(const Pose& p, const Vec6& ref) noexcept;

/// The IPOC's digits as a number (at most 20 digits; wraps beyond 2^64, as an opaque token may).
uint64_t ipocValue(const char* digits, std::size_t n) noexcept;

}  // namespace cell::rsi
