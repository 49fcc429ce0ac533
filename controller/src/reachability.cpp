#include "controller/reachability.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace cell {
namespace {

/// Walks the straight path from `from_pose` (joints `from`) through `targets` in IK steps of at
/// most `step_m` and 5 deg, each solved on the branch of the one before. `step(w, q, next, ds)`
/// sees every step (w the segment, ds its length) and may stop the walk by returning false.
/// Returns the segment where it stopped, or -1 when it went through; `status` is the IK's.
template <class Step>
int walkIk(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from, const std::vector<Pose>& targets,
           double step_m, rsi::IkStatus& status, rsi::Joints& last, Step&& step) {
  rsi::Joints q = from;
  Pose prev = from_pose;
  status = rsi::IkStatus::Ok;
  for (std::size_t w = 0; w < targets.size(); ++w) {
    const Pose& to = targets[w];
    const double len = (to.translation() - prev.translation()).norm();
    const double ang = Eigen::AngleAxisd(prev.linear().transpose() * to.linear()).angle();
    const int steps = std::max(1, static_cast<int>(std::ceil(std::max(len / step_m, ang / deg2rad(5.0)))));
    for (int s = 1; s <= steps; ++s) {
      rsi::Joints next{};
      status = k.inverse(interpolate(prev, to, static_cast<double>(s) / steps), q, next);
      if (status != rsi::IkStatus::Ok || !step(w, q, next, len / steps)) return static_cast<int>(w);
      q = next;
    }
    prev = to;
  }
  last = q;
  return -1;
}

}  // namespace

std::string ReachCheck::reason() const {
  if (ok) return "reachable";
  if (branch_change)
    return std::string(jump_axis >= 3 ? "a wrist flip or singularity" : "an IK branch change") + " (A" +
           std::to_string(jump_axis + 1) + " jumps) before waypoint " + std::to_string(waypoint + 1);
  return std::string(rsi::toString(status)) + " at waypoint " + std::to_string(waypoint + 1);
}

ReachCheck checkReach(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                      const std::vector<Pose>& flange_targets, double step_m) {
  ReachCheck r;
  r.waypoint = walkIk(k, from_pose, from, flange_targets, step_m, r.status, r.joints,
                      [&](std::size_t, const rsi::Joints& q, const rsi::Joints& next, double) {
                        // A large jump of an axis within one step is a change of branch: of
                        // a main axis, another arm configuration; of the wrist, a flip (the
                        // turn it had ran into A4's or A6's limit) or a whip past the wrist
                        // singularity. Neither can be followed on a straight line, and the
                        // robot keeps its configuration in a Cartesian correction.
                        for (std::size_t i = 0; i < 6; ++i)
                          if (std::abs(next[i] - q[i]) > 45.0) {
                            r.branch_change = true;
                            r.jump_axis = static_cast<int>(i);
                            return false;
                          }
                        return true;
                      });
  r.ok = r.waypoint < 0;
  return r;
}

double axisSpeedCap(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                    const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps, double step_m,
                    std::vector<double>* per_segment, std::optional<rsi::Joints>* end_joints) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  double cap = kNone;
  if (per_segment) per_segment->assign(flange_targets.size(), kNone);
  rsi::IkStatus status{};
  rsi::Joints last{};
  const int stopped = walkIk(k, from_pose, from, flange_targets, step_m, status, last,
                             [&](std::size_t w, const rsi::Joints& q, const rsi::Joints& next, double ds) {
                               double t_need = 0;  // the time the slowest axis needs for this step
                               for (std::size_t i = 0; i < 6; ++i)
                                 t_need = std::max(t_need, std::abs(next[i] - q[i]) / max_speed_dps[i]);
                               if (ds > 1e-6 && t_need > 0) {
                                 cap = std::min(cap, ds / t_need);
                                 if (per_segment) (*per_segment)[w] = std::min((*per_segment)[w], ds / t_need);
                               }
                               return true;
                             });
  if (end_joints) {
    if (stopped < 0 && !flange_targets.empty()) *end_joints = last;
    else end_joints->reset();
  }
  return cap;
}

}  // namespace cell
