#pragma once
// Reachability of a motion before it is sent: every waypoint and points along each straight
// segment between them must have an IK solution within the joint limits and outside the wrist
// singularity margin, continuing the branch of the previous one (a branch change on a straight
// Cartesian line means passing through a singularity).
#include <optional>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "kuka_rsi/kinematics.h"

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
/// does not solve (checkReach says why). `end_joints` (optional) gets the joints the walk ends
/// with at the last target, followed from `from` step by step, or nothing when it did not solve.
double axisSpeedCap(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                    const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps, double step_m = 0.02,
                    std::vector<double>* per_segment = nullptr, std::optional<rsi::Joints>* end_joints = nullptr);

}  // namespace cell
