#pragma once
// Reachability of a motion before it is sent: every waypoint and points along each straight
// segment between them must have an IK solution within the joint limits and outside the wrist
// singularity margin, continuing the branch of the previous one (a branch change on a straight
// Cartesian line means passing through a singularity).
#include <string>
#include <vector>

#include "common/geometry.h"
#include "kuka_rsi/config.h"
#include "kuka_rsi/kinematics.h"
#include "kuka_rsi/trajectory.h"

namespace cell {

struct ReachCheck {
  bool ok = true;
  int waypoint = -1;                 ///< the first waypoint (segment end) that failed
  rsi::IkStatus status = rsi::IkStatus::Ok;
  bool branch_change = false;        ///< the path passes a singularity between two branches
  int jump_axis = -1;                ///< with branch_change: the axis that jumps (0 = A1)
  rsi::Joints joints{};              ///< joints at the last waypoint (when ok)
  std::string reason() const;
};

/// From `from_pose` at joints `from` through `flange_targets` (T_B_E) in straight lines,
/// sampled every `step_m` (and every 5 deg of rotation).
ReachCheck checkReach(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                      const std::vector<Pose>& flange_targets, double step_m = 0.02);

/// The highest Cartesian speed [m/s] at which the straight path from `from_pose` (joints `from`)
/// through `flange_targets` keeps every axis within `max_speed_dps`: the smallest, over steps of
/// `step_m` (and 5 deg), of the step's length over the time its slowest axis needs. Infinity
/// for a path without translation (its rotation is the angular limits' business) or one that
/// does not solve (checkReach says why).
double axisSpeedCap(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                    const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps, double step_m = 0.02,
                    std::vector<double>* per_segment = nullptr);

/// One IK step of a segment: where it ends (the fraction of the segment's length) and the
/// highest Cartesian speed [m/s] at which no axis exceeds its limit over it (infinity: no
/// translation, or no axis moves).
struct CapStep {
  double s_end = 1;
  double cap_mps = 0;
};

/// The axis caps of axisSpeedCap, step by step: one list per target (empty for a segment that
/// does not solve from there on).
std::vector<std::vector<CapStep>> axisSpeedSteps(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                                                 const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps,
                                                 double step_m = 0.02);

/// A path with its slow stretches cut out of their segments.
struct SlowSplit {
  std::vector<Pose> targets;
  std::vector<rsi::SegmentOptions> options;
  int added = 0;  ///< targets added (0: the path as given)
};

/// A segment capped by its axes (near a wrist singularity a small Cartesian step is a large
/// turn of A4 or A6) is capped at its worst point over its whole length. Where the cap is low
/// over only part of it, the segment is cut there by points on its own line and turn, passed
/// through (vias): only the piece around the slow part keeps the low cap, widened on both sides
/// by `pad` times the distance the speed change takes at the limits, and the pieces before and
/// after it keep theirs. A cut is made only where it saves a fifth of the segment's time or
/// more, and at most `max_targets` targets in all. `options` are the segments' own (cap_mps as
/// axisSpeedCap gives it, 0 for none); a piece keeps its segment's straight head (the first) or
/// tail (the last) and its via.
SlowSplit splitSlowStretches(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options,
                             const std::vector<std::vector<CapStep>>& steps, const MotionLimits& limits, double pad,
                             int max_targets);

/// The worst ratio of an axis's speed to its limit along `t` sampled every dt_s, the joints
/// solved from `from` on (the branch of the sample before). Infinity when a sample does not
/// solve.
double worstAxisRate(const rsi::Kinematics& k, const rsi::Trajectory& t, const rsi::Joints& from,
                     const rsi::Joints& max_speed_dps, double dt_s = 0.004);

}  // namespace cell
