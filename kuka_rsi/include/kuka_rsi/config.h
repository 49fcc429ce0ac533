#pragma once
// Config of the robot link: RSI schema (tags, SENTYPE), endpoint, motion limits, workspace.
#include <array>
#include <stdexcept>
#include <string>

#include "kuka_rsi/kinematics.h"

namespace cell {

struct MotionLimits {
  double max_velocity_mps = 0.25;
  double max_acceleration_mps2 = 1.0;
  double max_jerk_mps3 = 10.0;
  double max_angular_velocity_dps = 45.0;
  double max_angular_acceleration_dps2 = 180.0;
  double max_angular_jerk_dps3 = 1800.0;
  double max_step_mm = 1.2;    ///< per-cycle clamp of the translational correction change
  double max_step_deg = 0.3;   ///< per-cycle clamp of the angular correction change
  double max_axis_step_deg = 0.3;  ///< axis mode: per-cycle clamp of each axis correction change
  template <class V>
  void visit(V& v) {
    v("max_velocity_mps", max_velocity_mps, 0.001, 2.0);
    v("max_acceleration_mps2", max_acceleration_mps2, 0.01, 20.0);
    v("max_jerk_mps3", max_jerk_mps3, 0.1, 500.0);
    v("max_angular_velocity_dps", max_angular_velocity_dps, 0.1, 360.0);
    v("max_angular_acceleration_dps2", max_angular_acceleration_dps2, 1.0, 5000.0);
    v("max_angular_jerk_dps3", max_angular_jerk_dps3, 1.0, 100000.0);
    v("max_step_mm", max_step_mm, 0.001, 10.0);
    v("max_step_deg", max_step_deg, 0.001, 5.0);
    v("max_axis_step_deg", max_axis_step_deg, 0.001, 5.0);
  }
};

/// What the corrections are (rsi.mode): Cartesian RKorr, or axis AK/AKorr.
enum class RsiMode { Cartesian, Axis };
inline const char* toString(RsiMode m) { return m == RsiMode::Axis ? "axis" : "cartesian"; }

struct RsiConfig {
  std::string listen_address = "127.0.0.1";
  int listen_port = 49152;
  std::string robot_address = "127.0.0.1";  ///< packets from any other address are dropped
  std::string sentype = "ImFree";            ///< must equal the robot-side SENTYPE
  RsiMode mode = RsiMode::Cartesian;
  std::string correction_tag;                ///< RKorr (cartesian); AK or AKorr (axis); empty: RKorr or AK by mode
  bool send_stop = true;                     ///< the robot config declares <Stop>
  std::string stop_tag = "Stop";
  std::string digout_tag = "DiO";            ///< vacuum valve: written as <DiO>0|1</DiO>
  std::string digin_tag = "DiL";             ///< vacuum sensor: read from <DiL>n</DiL>
  int digin_bit = 0;
  double cycle_ms = 4.0;                     ///< 4 (RSI 3.x #IPO_FAST) or 12 (#IPO, KR C2)
  int link_timeout_ms = 100;                 ///< silence after which the link counts as lost
  int rt_priority = 80;                      ///< SCHED_FIFO priority when permitted
  int cpu = -1;                              ///< pin the RSI thread to this CPU (-1: no)
  /// A standby answer thread pinned to this CPU (-1: none). Both threads wait for the robot's
  /// packets and whichever sees one first answers it, so a core taken away for a while (a
  /// hypervisor's steal, an SMI) delays the answer by the other thread's wake-up, not the stall.
  int standby_cpu = -1;
  /// With a standby: a cycle whose thread has not answered this long after it took the packet
  /// (the thread was stopped mid-cycle) is answered by the other thread with the last answer sent,
  /// its IPOC replaced, so the robot holds for that cycle instead of counting it late. 0: a
  /// quarter of cycle_ms; -1: never.
  int cover_after_us = 0;
  /// Busy-poll the socket from this long before the next packet is due (last packet + cycle_ms)
  /// until as long after it, instead of sleeping in poll(): no wake-up latency on the answer, at
  /// the price of 2 * busy_poll_us of CPU per cycle. 0 = always sleep.
  int busy_poll_us = 0;
  bool lock_memory = true;                   ///< mlockall at start
  /// Packets in a row with a non-finite or impossible number (or unparsable with an IPOC) after
  /// which the session holds and stops; each one alone is answered with the hold ramp.
  int bad_packets_to_stop = 3;
  std::array<double, 3> workspace_min_m{0.2, -0.6, 0.0};   ///< box for the flange position in B
  std::array<double, 3> workspace_max_m{1.2, 0.6, 1.4};
  MotionLimits limits;
  rsi::KinematicsConfig kinematics;               ///< the arm: reachability, axis mode

  /// The correction element actually written: the configured one, or the mode's default.
  std::string correctionTag() const {
    if (!correction_tag.empty()) return correction_tag;
    return mode == RsiMode::Axis ? "AK" : "RKorr";
  }
  /// Cross-key checks. Throws ConfigError naming the keys.
  void validate() const {
    const std::string tag = correctionTag();
    if (mode == RsiMode::Axis && tag == "RKorr")
      throw ConfigError("rsi.correction_tag: RKorr carries Cartesian corrections; rsi.mode axis needs AK or AKorr");
    if (mode == RsiMode::Cartesian && tag != "RKorr")
      throw ConfigError("rsi.correction_tag: " + tag + " carries axis corrections; rsi.mode cartesian needs RKorr");
    if (standby_cpu >= 0 && standby_cpu == cpu)
      throw ConfigError("rsi.standby_cpu: " + std::to_string(standby_cpu) +
                        " is rsi.cpu; the standby thread is there for when that CPU is taken away, so it needs another");
    if (cover_after_us >= cycle_ms * 1000.0)
      throw ConfigError("rsi.cover_after_us: " + std::to_string(cover_after_us) + " is not inside the cycle (rsi.cycle_ms: " +
                        std::to_string(static_cast<int>(cycle_ms * 1000.0)) + " us); the cover answer must reach the robot in the same cycle");
    for (std::size_t i = 0; i < 6; ++i)
      if (kinematics.min_deg[i] >= kinematics.max_deg[i])
        throw ConfigError("rsi.kinematics.min_deg[" + std::to_string(i) + "] must be below max_deg");
    for (std::size_t i = 0; i < 3; ++i)
      if (workspace_min_m[i] >= workspace_max_m[i])
        throw ConfigError("rsi.workspace_min_m[" + std::to_string(i) + "] must be below workspace_max_m");
  }

  template <class V>
  void visit(V& v) {
    v("listen_address", listen_address);
    v("listen_port", listen_port, 0, 65535);
    v("robot_address", robot_address);
    v("sentype", sentype);
    v.choice("mode", mode, {{"cartesian", RsiMode::Cartesian}, {"axis", RsiMode::Axis}});
    v.choice("correction_tag", correction_tag, {"", "RKorr", "AK", "AKorr"});
    v("send_stop", send_stop);
    v("stop_tag", stop_tag);
    v("digout_tag", digout_tag);
    v("digin_tag", digin_tag);
    v("digin_bit", digin_bit, 0, 63);
    v("cycle_ms", cycle_ms, 1.0, 20.0);
    v("link_timeout_ms", link_timeout_ms, 5, 10000);
    v("rt_priority", rt_priority, 0, 99);
    v("cpu", cpu, -1, 1023);
    v("standby_cpu", standby_cpu, -1, 1023);
    v("busy_poll_us", busy_poll_us, 0, 2000);
    v("cover_after_us", cover_after_us, -1, 20000);
    v("lock_memory", lock_memory);
    v("bad_packets_to_stop", bad_packets_to_stop, 1, 1000);
    v("workspace_min_m", workspace_min_m, -5.0, 5.0);
    v("workspace_max_m", workspace_max_m, -5.0, 5.0);
    v("limits", limits);
    v("kinematics", kinematics);
  }
};

/// The simulated robot controller (mock KRC).
struct SimRobotConfig {
  std::string target_address = "127.0.0.1";  ///< where the endpoint listens
  int target_port = 49152;
  double cycle_ms = 4.0;
  int timeout_packets = 100;        ///< consecutive late answers before RSITimeout
  double max_correction_mm = 2000;  ///< correction beyond this stops the robot
  double max_axis_speed_mps = 0.5;  ///< follows the commanded pose at most this fast
  double max_joint_speed_dps = 180;  ///< axis mode: each joint follows at most this fast
  double max_axis_correction_deg = 400;  ///< axis mode: a correction beyond this stops the robot
  std::array<double, 6> home_xyzabc{650, 0, 900, 0, 0, 180};  ///< start pose, mm / deg
  /// Real time only: SCHED_FIFO priority of the simulated robot's thread when permitted (0: none).
  /// A real robot is its own machine, so a busy cell PC must not silence it; below the RSI thread's.
  int rt_priority = 70;
  template <class V>
  void visit(V& v) {
    v("target_address", target_address);
    v("rt_priority", rt_priority, 0, 99);
    v("target_port", target_port, 1, 65535);
    v("cycle_ms", cycle_ms, 1.0, 20.0);
    v("timeout_packets", timeout_packets, 1, 100000);
    v("max_correction_mm", max_correction_mm, 1.0, 100000.0);
    v("max_axis_speed_mps", max_axis_speed_mps, 0.01, 5.0);
    v("max_joint_speed_dps", max_joint_speed_dps, 1.0, 2000.0);
    v("max_axis_correction_deg", max_axis_correction_deg, 1.0, 10000.0);
    v("home_xyzabc", home_xyzabc, -10000.0, 10000.0);
  }
};

}  // namespace cell
