#include "kuka_rsi/rsi_cycle.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

namespace cell::rsi {
namespace {

constexpr double kRestEps = 1e-9;  // a step below this (mm or deg) is rest

bool finite6(const Vec6& v) {
  for (double x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

void tagOrThrow(std::array<char, kMaxTag>& dst, const std::string& name, const char* key) {
  if (!setTag(dst, name.c_str())) throw ConfigError(std::string("rsi.") + key + ": '" + name + "' is not a valid XML tag name");
}

bool atRest(const Vec6& v) {
  for (double x : v)
    if (std::abs(x) > kRestEps) return false;
  return true;
}

double norm(const Vec6& v, std::size_t b, std::size_t e) {
  double s = 0;
  for (std::size_t i = b; i < e; ++i) s += v[i] * v[i];
  return std::sqrt(s);
}

}  // namespace

const char* toString(HoldReason r) {
  switch (r) {
    case HoldReason::None: return "none";
    case HoldReason::Requested: return "requested";
    case HoldReason::BadValues: return "bad_values";
    case HoldReason::StartOutside: return "start_outside_limits";
    case HoldReason::WorkspaceLimit: return "workspace_limit";
    case HoldReason::JointLimit: return "joint_limit";
    case HoldReason::Unreachable: return "unreachable";
    case HoldReason::StartMismatch: return "start_mismatch";
    case HoldReason::NoStartPose: return "no_start_pose";
  }
  return "?";
}

const char* describe(HoldReason r) {
  switch (r) {
    case HoldReason::None: return "no reason recorded";
    case HoldReason::Requested: return "held or stopped on request";
    case HoldReason::BadValues: return "the robot sent non-finite or impossible values (check the RSI config's RIst/AIPos objects)";
    case HoldReason::StartOutside:
      return "RSI started with the flange outside rsi.workspace_min_m/max_m or a joint outside rsi.kinematics limits: "
             "move the arm inside on the pendant, or fix the limits";
    case HoldReason::WorkspaceLimit: return "the motion would have left the workspace box (rsi.workspace_min_m/max_m)";
    case HoldReason::JointLimit: return "the motion would have taken a joint past its limit (rsi.kinematics.min_deg/max_deg)";
    case HoldReason::Unreachable: return "a pose on the path has no IK solution";
    case HoldReason::StartMismatch: return "the motion did not start where the arm was, or the arm was still moving";
    case HoldReason::NoStartPose: return "no valid RSI start pose yet";
  }
  return "?";
}

uint64_t ipocValue(const char* digits, std::size_t n) noexcept {
  uint64_t v = 0;
  for (std::size_t i = 0; i < n && i < 20; ++i) v = v * 10 + static_cast<uint64_t>(digits[i] - '0');
  return v;
}

Vec6 xyzabcNear(const Pose& p, const Vec6& ref) noexcept {
  const KukaPose k = kukaFromPose(p);
  Vec6 v{k.x_mm, k.y_mm, k.z_mm, k.a_deg, k.b_deg, k.c_deg};
  for (std::size_t i = 3; i < 6; ++i) {
    // v - 360 k with k the whole turns that bring it into (ref - 180, ref + 180].
    const double d = v[i] - ref[i];
    if (std::isfinite(d)) v[i] -= 360.0 * std::ceil((d - 180.0) / 360.0);
  }
  return v;
}

CycleLimits CycleLimits::from(const RsiConfig& cfg) {
  CycleLimits l;
  const double dt = cfg.cycle_ms * 1e-3;
  const MotionLimits& m = cfg.limits;
  l.cycle_s = dt;
  l.step_mm = m.max_step_mm;
  l.step_deg = m.max_step_deg;
  l.axis_step_deg = m.max_axis_step_deg;
  l.acc_mm = m.max_acceleration_mps2 * 1e3 * dt * dt;
  l.acc_deg = m.max_angular_acceleration_dps2 * dt * dt;
  l.jerk_mm = m.max_jerk_mps3 * 1e3 * dt * dt * dt;
  l.jerk_deg = m.max_angular_jerk_dps3 * dt * dt * dt;
  for (std::size_t i = 0; i < 3; ++i) {
    l.box_min_mm[i] = cfg.workspace_min_m[i] * 1e3;
    l.box_max_mm[i] = cfg.workspace_max_m[i] * 1e3;
  }
  const KinematicsConfig& k = cfg.kinematics;
  l.joint_min_deg = k.min_deg;
  l.joint_max_deg = k.max_deg;
  for (std::size_t i = 0; i < 6; ++i) {
    // No joint is a whole turn beyond its own limits.
    l.joint_sane_min_deg[i] = k.min_deg[i] - 360.0;
    l.joint_sane_max_deg[i] = k.max_deg[i] + 360.0;
  }
  // The stretched arm from the base, plus a metre for a tool (RIst is the TCP when the robot
  // has one configured), plus where the base sits.
  const double reach = std::abs(k.shoulder_offset_m) + std::abs(k.shoulder_height_m) + k.upper_arm_m +
                       std::hypot(k.forearm_m, k.elbow_offset_m) + k.flange_m + 1.0 +
                       k.base_in_root.pose().translation().norm();
  l.max_position_mm = reach * 1e3;
  l.bad_packets_to_stop = cfg.bad_packets_to_stop;
  return l;
}

RsiCycle::RsiCycle(const RsiConfig& cfg, const Kinematics& kin)
    : lim_(CycleLimits::from(cfg)), motion_(cfg.limits), kin_(kin) {
  cfg.validate();
  tagOrThrow(rob_schema_.digin_tag, cfg.digin_tag, "digin_tag");
  tagOrThrow(schema_.sentype, cfg.sentype, "sentype");
  tagOrThrow(schema_.correction_tag, cfg.correctionTag(), "correction_tag");
  tagOrThrow(schema_.stop_tag, cfg.stop_tag, "stop_tag");
  if (cfg.digout_tag.empty()) schema_.digout_tag[0] = 0;
  else tagOrThrow(schema_.digout_tag, cfg.digout_tag, "digout_tag");
  schema_.axis = cfg.mode == RsiMode::Axis;
  schema_.send_stop = cfg.send_stop;
  digin_bit_ = static_cast<unsigned>(cfg.digin_bit);
}

MotionLimits RsiCycle::trajectoryLimits(double max_velocity_mps) const {
  MotionLimits l = motion_;
  l.max_velocity_mps = std::min(l.max_velocity_mps, 0.95 * lim_.step_mm * 1e-3 / lim_.cycle_s);
  l.max_angular_velocity_dps = std::min(l.max_angular_velocity_dps, 0.95 * lim_.step_deg / lim_.cycle_s);
  if (max_velocity_mps > 0) l.max_velocity_mps = std::min(l.max_velocity_mps, max_velocity_mps);
  return l;
}

MotionLimits trajectoryLimits(const RsiConfig& cfg, double max_velocity_mps) {
  const Kinematics kin(cfg.kinematics);
  return RsiCycle(cfg, kin).trajectoryLimits(max_velocity_mps);
}

void RsiCycle::newSession(CycleState& s) noexcept {
  const CycleCounters n = s.n;
  s = CycleState{};
  s.n = n;
}

bool RsiCycle::plausible(const RobFrame& f) const noexcept {
  auto pose_ok = [&](const Vec6& p) {
    if (!finite6(p)) return false;
    if (std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) > lim_.max_position_mm) return false;
    for (std::size_t i = 3; i < 6; ++i)
      if (std::abs(p[i]) > lim_.max_angle_deg) return false;
    return true;
  };
  auto joints_ok = [&](const Vec6& q) {
    if (!finite6(q)) return false;
    for (std::size_t i = 0; i < 6; ++i)
      if (q[i] < lim_.joint_sane_min_deg[i] || q[i] > lim_.joint_sane_max_deg[i]) return false;
    return true;
  };
  return (!f.has_rist || pose_ok(f.rist)) && (!f.has_rsol || pose_ok(f.rsol)) && (!f.has_aipos || joints_ok(f.aipos)) &&
         (!f.has_aspos || joints_ok(f.aspos));
}

double RsiCycle::boxExcess(const double* p) const noexcept {
  double e2 = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    const double d = std::max({lim_.box_min_mm[i] - p[i], p[i] - lim_.box_max_mm[i], 0.0});
    e2 += d * d;
  }
  return std::sqrt(e2);
}

double RsiCycle::jointExcess(const Vec6& q) const noexcept {
  double e = 0;
  for (std::size_t i = 0; i < 6; ++i) e += std::max({lim_.joint_min_deg[i] - q[i], q[i] - lim_.joint_max_deg[i], 0.0});
  return e;
}

Vec6 RsiCycle::commandedPose(const CycleState& s, const Vec6& corr) const noexcept {
  Vec6 c{};
  if (!schema_.axis) {
    for (std::size_t i = 0; i < 6; ++i) c[i] = s.start[i] + corr[i];
    return c;
  }
  Vec6 q{};
  for (std::size_t i = 0; i < 6; ++i) q[i] = s.joints_start[i] + corr[i];
  return xyzabcNear(kin_.forward(q), s.m.commanded);
}

void RsiCycle::latchStart(CycleState& s, const RobFrame& f) const noexcept {
  if (schema_.axis) {
    s.joints_start = f.has_aspos ? f.aspos : f.aipos;
    s.start = xyzabcNear(kin_.forward(s.joints_start), f.has_rist ? f.rist : Vec6{});
    s.m.joints_commanded = s.joints_start;
    s.outside_limits = jointExcess(s.joints_start) > 0 || boxExcess(s.start.data()) > 0;
  } else {
    s.start = f.rist;
    s.outside_limits = boxExcess(s.start.data()) > 0;
  }
  s.m.commanded = s.start;
  s.m.corr = {};
  s.m.vel = {};
  s.m.acc = {};
  s.have_start = true;
  if (s.outside_limits) s.hold_reason = HoldReason::StartOutside;
}

void RsiCycle::endMotion(CycleState& s, HoldReason why, bool failed, CycleResult& r) const noexcept {
  MotionState& m = s.m;
  if (m.active) {
    m.active = nullptr;
    r.release_trajectory = true;
    if (!m.trajectory_done && failed) {
      m.trajectory_failed = true;
      m.failure = why;
    }
  }
  if (!atRest(m.vel)) m.ramping = true;
}

void RsiCycle::takeTrajectory(CycleState& s, const Trajectory* t, bool had_start, CycleResult& r) const noexcept {
  MotionState& m = s.m;
  HoldReason why = HoldReason::None;
  if (!had_start) why = HoldReason::NoStartPose;
  else if (m.stop_pending || m.stopping) why = HoldReason::Requested;
  else if (m.ramping || norm(m.vel, 0, 3) > lim_.acc_mm || norm(m.vel, 3, 6) > lim_.acc_deg) {
    // Still moving: more than one cycle's acceleration from rest (the last step of a finished
    // trajectory is far below that, and stopping from it is within the limit).
    why = HoldReason::StartMismatch;
  }
  else {
    // It must start where the arm is commanded now: anything else is a jump.
    const Vec6 from = xyzabcNear(t->startPose(), m.commanded);
    double dp = 0, da = 0;
    for (std::size_t i = 0; i < 3; ++i) dp = std::max(dp, std::abs(from[i] - m.commanded[i]));
    for (std::size_t i = 3; i < 6; ++i) da = std::max(da, std::abs(from[i] - m.commanded[i]));
    if (!(dp <= 1e-3 && da <= 1e-3)) why = HoldReason::StartMismatch;
    // Every waypoint inside the box (the endpoint refuses others before they get here): a
    // straight path between them then stays inside, and from a start outside it only goes in.
    for (int i = 0; i < t->segments() && why == HoldReason::None; ++i) {
      const Eigen::Vector3d p = t->waypoint(i).translation() * 1e3;
      if (boxExcess(p.data()) > 1e-6) why = HoldReason::WorkspaceLimit;
    }
  }
  if (m.active) endMotion(s, HoldReason::Requested, false, r);  // replaced
  m.trajectory_id = t->id();
  m.trajectory_done = false;
  m.trajectory_failed = why != HoldReason::None;
  m.failure = why;
  if (why != HoldReason::None) {
    ++s.n.refused_trajectories;
    r.release_trajectory = true;
    return;
  }
  m.active = t;
  m.traj_cycles = 0;
}

bool RsiCycle::follow(CycleState& s, Vec6& next, HoldReason& why) const noexcept {
  MotionState& m = s.m;
  ++m.traj_cycles;
  // Trajectory time advances one cycle per fresh packet, not with the wall clock: the robot
  // interpolates in whole cycles, and a packet's arrival jitter must not shake the command.
  const double ts = static_cast<double>(m.traj_cycles) * lim_.cycle_s;
  const Pose target = m.active->sample(ts);
  if (schema_.axis) {
    Joints q{};
    if (kin_.inverse(target, m.joints_commanded, q) != IkStatus::Ok) {
      ++s.n.ik_failures;
      why = HoldReason::Unreachable;
      return false;
    }
    for (std::size_t i = 0; i < 6; ++i) next[i] = q[i] - s.joints_start[i];
  } else {
    // Angles unwrapped near the last command: continuous however far the tool turns.
    const Vec6 p = xyzabcNear(target, s.m.commanded);
    for (std::size_t i = 0; i < 6; ++i) next[i] = p[i] - s.start[i];
  }
  if (!finite6(next)) {
    why = HoldReason::Unreachable;
    return false;
  }
  if (ts >= m.active->duration()) m.trajectory_done = true;
  return true;
}

bool RsiCycle::ramp(const CycleState& s, Vec6& next) const noexcept {
  // Decelerate the flange along its last step's direction (a straight segment of the path:
  // the trajectories are straight between waypoints), translation and rotation each: the speed
  // falls by at most the acceleration limit per cycle, and the deceleration grows by at most the
  // jerk limit per cycle. A speed below one cycle's acceleration stops in that cycle. Never
  // faster than the trajectory itself would have stopped at its waypoint, so never beyond it.
  const MotionState& m = s.m;
  struct Group {
    std::size_t b, e;
    double acc, jerk;
  };
  const Group groups[2] = {{0, 3, lim_.acc_mm, lim_.jerk_mm}, {3, 6, lim_.acc_deg, lim_.jerk_deg}};
  Vec6 pose = m.commanded;
  for (const Group& g : groups) {
    const double speed = norm(m.vel, g.b, g.e);
    if (!(speed > g.acc)) continue;  // stops now (also NaN: stays)
    double along = 0;  // the last acceleration along the motion
    for (std::size_t i = g.b; i < g.e; ++i) along += m.acc[i] * m.vel[i] / speed;
    const double a = std::clamp(along - g.jerk, -g.acc, g.acc);
    const double scale = std::max(0.0, speed + a) / speed;
    for (std::size_t i = g.b; i < g.e; ++i) pose[i] = m.commanded[i] + m.vel[i] * scale;
  }
  next = m.corr;
  if (!schema_.axis) {
    for (std::size_t i = 0; i < 6; ++i) next[i] = pose[i] - s.start[i];
    return true;
  }
  // Axis mode: the joints that put the flange there, on the branch the arm is on.
  Joints q{};
  if (kin_.inverse(poseFromKuka({pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]}), m.joints_commanded, q) != IkStatus::Ok)
    return false;
  for (std::size_t i = 0; i < 6; ++i) next[i] = q[i] - s.joints_start[i];
  return true;
}

bool RsiCycle::clampStep(const Vec6& prev, Vec6& next) const noexcept {
  bool cut = false;
  if (schema_.axis) {
    for (std::size_t i = 0; i < 6; ++i) {
      double d = next[i] - prev[i];
      if (!std::isfinite(d)) d = 0, cut = true;
      if (std::abs(d) > lim_.axis_step_deg) d = std::copysign(lim_.axis_step_deg, d), cut = true;
      next[i] = prev[i] + d;
    }
    return cut;
  }
  // Translation as a vector, so that the direction of motion is kept.
  double d[3];
  double n2 = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    d[i] = next[i] - prev[i];
    n2 += d[i] * d[i];
  }
  const double n = std::sqrt(n2);
  if (!std::isfinite(n)) {
    for (std::size_t i = 0; i < 3; ++i) next[i] = prev[i];
    cut = true;
  } else if (n > lim_.step_mm) {
    const double s = lim_.step_mm / n;
    for (std::size_t i = 0; i < 3; ++i) next[i] = prev[i] + d[i] * s;
    cut = true;
  }
  for (std::size_t i = 3; i < 6; ++i) {
    double a = next[i] - prev[i];
    if (!std::isfinite(a)) a = 0, cut = true;
    if (std::abs(a) > lim_.step_deg) a = std::copysign(lim_.step_deg, a), cut = true;
    next[i] = prev[i] + a;
  }
  return cut;
}

HoldReason RsiCycle::limitCrossed(const CycleState& s, const Vec6& next, Vec6& pose) const noexcept {
  // Inside, or (a session that started outside) no further out than the arm is now.
  auto furtherOut = [](double after, double before) { return after > 1e-9 && after > before + 1e-9; };
  pose = commandedPose(s, next);
  if (furtherOut(boxExcess(pose.data()), boxExcess(s.m.commanded.data()))) return HoldReason::WorkspaceLimit;
  if (!schema_.axis) return HoldReason::None;
  Vec6 q{};
  for (std::size_t i = 0; i < 6; ++i) q[i] = s.joints_start[i] + next[i];
  return furtherOut(jointExcess(q), jointExcess(s.m.joints_commanded)) ? HoldReason::JointLimit : HoldReason::None;
}

void RsiCycle::countLimit(CycleState& s, HoldReason why) noexcept {
  if (why == HoldReason::WorkspaceLimit) ++s.n.clamped_workspace;
  if (why == HoldReason::JointLimit) ++s.n.clamped_joint_limits;
}

bool RsiCycle::answerAgain(CycleState& s, uint64_t ipoc, const CycleRequests& req) const noexcept {
  // The packet just answered, again (a duplicated datagram; a lockstep keep-alive): the same
  // cycle, so the same answer, with nothing stepped on. A stop not yet begun is the exception.
  CycleCounters& n = s.n;
  if (s.tx_len > 0 && ipoc == s.last_ipoc) {
    ++n.duplicates;
    if (!(req.stop && !s.m.stop_pending && !s.m.stopping)) return true;
  } else if (s.last_ipoc != 0) {
    const int64_t step = static_cast<int64_t>(ipoc - s.last_ipoc);
    if (s.ipoc_step == 0 && step > 0) s.ipoc_step = step;
    else if (step != s.ipoc_step) ++n.ipoc_gaps;
  }
  s.last_ipoc = ipoc;
  return false;
}

bool RsiCycle::readRobot(CycleState& s, bool parsed, const RobFrame& f, CycleResult& r) const noexcept {
  // What the robot says, checked where it enters: nothing not finite or impossible is used.
  CycleCounters& n = s.n;
  const bool sane = parsed && plausible(f);
  if (parsed && !sane) ++n.bad_values;
  s.bad_run = sane ? 0 : s.bad_run + 1;
  if (!sane) return false;
  if (schema_.axis) {
    if (f.has_aipos || f.has_aspos) {
      if (!s.have_start) latchStart(s, f);
      s.joints_actual = f.has_aipos ? f.aipos : f.aspos;
      s.actual = f.has_rist ? f.rist : xyzabcNear(kin_.forward(s.joints_actual), s.start);
      r.pose_valid = true;
    } else {
      ++n.missing_axis;
    }
    if (!f.has_rist) ++n.missing_rist;
  } else if (f.has_rist) {
    if (!s.have_start) latchStart(s, f);
    s.actual = f.rist;
    r.pose_valid = true;
  } else {
    ++n.missing_rist;
  }
  if (f.has_digin) s.vacuum_sensor = ((f.digin >> digin_bit_) & 1u) != 0;
  return true;
}

void RsiCycle::applyRequests(CycleState& s, bool sane, bool had_start, const CycleRequests& req, CycleResult& r) const noexcept {
  // Bad values, a hold and a stop each end the motion, which then ramps down.
  MotionState& m = s.m;
  if (!sane) {
    endMotion(s, HoldReason::BadValues, true, r);
    if (s.bad_run >= lim_.bad_packets_to_stop && !m.stop_pending && !m.stopping) {
      m.stop_pending = true;
      s.hold_reason = HoldReason::BadValues;
    }
  }
  if (req.stop && !m.stop_pending && !m.stopping) {
    m.stop_pending = true;
    if (s.hold_reason == HoldReason::None || s.hold_reason == HoldReason::StartOutside) s.hold_reason = HoldReason::Requested;
  }
  if (req.hold || m.stop_pending) endMotion(s, HoldReason::Requested, true, r);
  if (req.offered) takeTrajectory(s, req.offered, had_start, r);
}

Vec6 RsiCycle::nextCorrection(CycleState& s, CycleResult& r) const noexcept {
  MotionState& m = s.m;
  Vec6 next = m.corr;
  if (m.active && !m.ramping) {
    HoldReason why = HoldReason::None;
    Vec6 pose{};
    if (follow(s, next, why)) why = limitCrossed(s, next, pose);
    if (why != HoldReason::None) {
      // The motion cannot go on: it ends as failed and ramps down from here.
      countLimit(s, why);
      m.trajectory_done = false;
      endMotion(s, why, true, r);
      next = m.corr;
    }
  }
  if (m.ramping && !ramp(s, next)) ++s.n.ik_failures;
  return next;
}

void RsiCycle::commit(CycleState& s, Vec6 next, CycleResult& r) const noexcept {
  MotionState& m = s.m;
  if (clampStep(m.corr, next)) {
    ++s.n.clamped_steps;
    m.trajectory_done = false;  // done only when the clamped command has reached the end
  }
  // The last guard: motions that would leave a limit end before (nextCorrection), so this only
  // stops a ramp or a clamped step that would still cross one; that step is not taken.
  Vec6 commanded{};
  const HoldReason crossed = limitCrossed(s, next, commanded);
  if (crossed != HoldReason::None) {
    countLimit(s, crossed);
    next = m.corr;
    commanded = m.commanded;
    if (m.active) {
      m.trajectory_done = false;
      endMotion(s, crossed, true, r);
    }
  }
  for (std::size_t i = 0; i < 6; ++i) {
    const double vel = commanded[i] - m.commanded[i];
    m.acc[i] = vel - m.vel[i];
    m.vel[i] = vel;
  }
  m.corr = next;
  m.commanded = commanded;
  if (schema_.axis)
    for (std::size_t i = 0; i < 6; ++i) m.joints_commanded[i] = s.joints_start[i] + next[i];
  if (m.ramping && atRest(m.vel)) m.ramping = false;
  const bool inside = boxExcess(m.commanded.data()) <= 0 && (!schema_.axis || jointExcess(m.joints_commanded) <= 0);
  if (s.outside_limits && inside) {
    s.outside_limits = false;  // moved inside
    if (s.hold_reason == HoldReason::StartOutside) s.hold_reason = HoldReason::None;
  }
}

CycleResult RsiCycle::step(CycleState& s, ParseResult parse, const RobFrame& f, const CycleRequests& req) const noexcept {
  CycleResult r;
  CycleCounters& n = s.n;
  ++n.parse_result[static_cast<std::size_t>(parse) % kParseResultCount];
  if (parse != ParseResult::Ok) ++n.parse_errors;
  if (f.ipoc_len == 0) return r;  // nothing to echo: no answer is possible
  if (f.has_delay && f.delay > 0) {
    ++n.late_seen;
    n.max_delay = std::max(n.max_delay, f.delay);
  }
  if (answerAgain(s, ipocValue(f.ipoc.data(), f.ipoc_len), req)) {
    r.len = s.tx_len;
    r.duplicate = true;
    return r;
  }
  r.fresh = true;
  const bool had_start = s.have_start;  // the cycle that latches the start answers 0, always
  const bool sane = readRobot(s, parse == ParseResult::Ok, f, r);
  applyRequests(s, sane, had_start, req, r);
  if (s.have_start) commit(s, nextCorrection(s, r), r);
  MotionState& m = s.m;
  if (m.stop_pending && !m.ramping && !m.active && atRest(m.vel)) m.stopping = true;
  SenFrame sen;
  if (s.have_start) sen.correction = m.corr;
  sen.digout = req.vacuum;
  sen.stop = m.stopping;
  s.tx_len = writeSen(schema_, sen, f.ipoc.data(), f.ipoc_len, s.tx, sizeof s.tx);
  r.len = s.tx_len;
  return r;
}

}  // namespace cell::rsi

namespace cell::rsi {

MotionLimits slowedBy(const MotionLimits& l, double f) {
  MotionLimits s = l;
  s.max_velocity_mps *= f;
  s.max_angular_velocity_dps *= f;
  s.max_acceleration_mps2 *= f * f;
  s.max_angular_acceleration_dps2 *= f * f;
  s.max_jerk_mps3 *= f * f * f;
  s.max_angular_jerk_dps3 *= f * f * f;
  return s;
}

double axisSlowdown(const RsiConfig& cfg, double max_rate_dps) {
  const double allowed = 0.9 * cfg.limits.max_axis_step_deg / (cfg.cycle_ms * 1e-3);
  return max_rate_dps > allowed ? allowed / max_rate_dps : 1.0;
}

bool axisPathReachable(const Kinematics& kin, const Trajectory& t, const Joints& from, std::string& why, double* max_rate_dps) {
  // The RT thread follows the nearest IK branch cycle by cycle; check here, at a finer step
  // than any joint could jump, that such a chain exists without a branch change and within
  // the joint limits (IK solutions outside them are not solutions).
  constexpr int kMaxSamples = 20000;
  const double dt = std::max(0.002, std::min(0.02, t.duration() / 2000.0));
  if (!(t.duration() / dt < kMaxSamples)) {
    why = "trajectory of " + std::to_string(t.duration()) + " s is longer than the " + std::to_string(kMaxSamples * dt) + " s that can be checked";
    return false;
  }
  Joints q = from;
  double rate = 0;
  for (int k = 0;; ++k) {
    const double tc = std::min(k * dt, t.duration());
    Joints next{};
    const IkStatus st = kin.inverse(t.sample(tc), q, next);
    if (st != IkStatus::Ok) {
      why = "pose at t=" + std::to_string(tc) + " s has no IK solution (" + toString(st) + ")";
      return false;
    }
    for (std::size_t i = 0; i < 6; ++i) {
      // The chain starts at the joints the arm has (a start outside the limits has no such
      // solution), and no joint jumps between two samples.
      if (std::abs(next[i] - q[i]) > (k > 0 ? 30.0 : 0.01)) {
        why = (k > 0 ? "IK branch change at t=" + std::to_string(tc) + " s (A" : "the path does not start at the arm's joints (A") +
              std::to_string(i + 1) + " differs by " + std::to_string(next[i] - q[i]) + " deg; a joint outside its limits?)";
        return false;
      }
    }
    for (std::size_t i = 0; i < 6 && k > 0; ++i) rate = std::max(rate, std::abs(next[i] - q[i]) / dt);
    q = next;
    if (tc >= t.duration()) {
      if (max_rate_dps) *max_rate_dps = rate;
      return true;
    }
  }
}

}  // namespace cell::rsi
