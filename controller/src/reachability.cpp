#include "controller/reachability.h"

#include <algorithm>
#include <cmath>

namespace cell {

std::string ReachCheck::reason() const {
  if (ok) return "reachable";
  if (branch_change) return "IK branch change (a singularity) before waypoint " + std::to_string(waypoint + 1);
  return std::string(rsi::toString(status)) + " at waypoint " + std::to_string(waypoint + 1);
}

ReachCheck checkReach(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                      const std::vector<Pose>& flange_targets, double step_m) {
  ReachCheck r;
  rsi::Joints q = from;
  Pose prev = from_pose;
  for (std::size_t w = 0; w < flange_targets.size(); ++w) {
    const Pose& to = flange_targets[w];
    const double len = (to.translation() - prev.translation()).norm();
    const double ang = Eigen::AngleAxisd(prev.linear().transpose() * to.linear()).angle();
    const int steps = std::max(1, static_cast<int>(std::ceil(std::max(len / step_m, ang / deg2rad(5.0)))));
    for (int s = 1; s <= steps; ++s) {
      rsi::Joints next{};
      const rsi::IkStatus st = k.inverse(interpolate(prev, to, static_cast<double>(s) / steps), q, next);
      bool jump = false;
      for (std::size_t i = 0; i < 3 && st == rsi::IkStatus::Ok; ++i) jump = jump || std::abs(next[i] - q[i]) > 45.0;
      if (st != rsi::IkStatus::Ok || jump) {
        r.ok = false;
        r.waypoint = static_cast<int>(w);
        r.status = st;
        r.branch_change = jump;
        return r;
      }
      q = next;
    }
    prev = to;
  }
  r.joints = q;
  return r;
}

}  // namespace cell
