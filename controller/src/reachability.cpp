#include "controller/reachability.h"

#include <algorithm>
#include <cmath>
#include <limits>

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

double axisSpeedCap(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                    const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps, double step_m,
                    std::vector<double>* per_segment) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  double cap = kNone;
  if (per_segment) per_segment->assign(flange_targets.size(), kNone);
  rsi::Joints q = from;
  Pose prev = from_pose;
  for (std::size_t w = 0; w < flange_targets.size(); ++w) {
    const Pose& to = flange_targets[w];
    const double len = (to.translation() - prev.translation()).norm();
    const double ang = Eigen::AngleAxisd(prev.linear().transpose() * to.linear()).angle();
    const int steps = std::max(1, static_cast<int>(std::ceil(std::max(len / step_m, ang / deg2rad(5.0)))));
    for (int s = 1; s <= steps; ++s) {
      rsi::Joints next{};
      if (k.inverse(interpolate(prev, to, static_cast<double>(s) / steps), q, next) != rsi::IkStatus::Ok) return cap;
      double t_need = 0;  // the time the slowest axis needs for this step
      for (std::size_t i = 0; i < 6; ++i) t_need = std::max(t_need, std::abs(next[i] - q[i]) / max_speed_dps[i]);
      const double ds = len / steps;
      if (ds > 1e-6 && t_need > 0) {
        cap = std::min(cap, ds / t_need);
        if (per_segment) (*per_segment)[w] = std::min((*per_segment)[w], ds / t_need);
      }
      q = next;
    }
    prev = to;
  }
  return cap;
}

}  // namespace cell
