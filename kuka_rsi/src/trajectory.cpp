#include "kuka_rsi/trajectory.h"

#include <algorithm>
#include <cmath>

namespace cell::rsi {
namespace {

double quinticDuration(double d, double v, double a, double j) {
  if (d <= 0) return 0.0;
  return std::max({1.875 * d / v, std::sqrt(5.7735026919 * d / a), std::cbrt(60.0 * d / j)});
}

double quintic(double tau) {
  tau = std::clamp(tau, 0.0, 1.0);
  return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
}

}  // namespace

namespace {
/// Time from rest to speed u under acceleration a and jerk j (symmetric S-curve), and the
/// distance covered meanwhile.
void rampTo(double u, double a, double j, double& t, double& d) {
  t = u >= a * a / j ? u / a + a / j : 2.0 * std::sqrt(u / j);
  d = 0.5 * u * t;
}

/// The time-optimal rest-to-rest duration of distance L under v, a and j (7-phase profile).
double fastest(double L, double v, double a, double j) {
  if (L <= 0) return 0;
  double t = 0, d = 0;
  rampTo(v, a, j, t, d);
  if (2 * d <= L) return 2 * t + (L - 2 * d) / v;
  double lo = 0, hi = v;  // the peak speed that ramps up and down in exactly L
  for (int i = 0; i < 60; ++i) {
    const double u = 0.5 * (lo + hi);
    rampTo(u, a, j, t, d);
    (2 * d > L ? hi : lo) = u;
  }
  rampTo(lo, a, j, t, d);
  return 2 * t;
}
}  // namespace

double Trajectory::fastestDuration(double length_m, double angle_rad, const MotionLimits& l, double speed_cap_mps) {
  const double v = speed_cap_mps > 0 ? std::min(speed_cap_mps, l.max_velocity_mps) : l.max_velocity_mps;
  const double tt = fastest(length_m, v, l.max_acceleration_mps2, l.max_jerk_mps3);
  const double tr = fastest(rad2deg(angle_rad), l.max_angular_velocity_dps, l.max_angular_acceleration_dps2, l.max_angular_jerk_dps3);
  return std::max(tt, tr);
}

double Trajectory::segmentDuration(double length_m, double angle_rad, const MotionLimits& l) {
  const double tt = quinticDuration(length_m, l.max_velocity_mps, l.max_acceleration_mps2, l.max_jerk_mps3);
  const double tr = quinticDuration(rad2deg(angle_rad), l.max_angular_velocity_dps, l.max_angular_acceleration_dps2,
                                    l.max_angular_jerk_dps3);
  return std::max({tt, tr, 1e-3});
}

bool Trajectory::build(const Pose& start, const Pose* targets, int n, const MotionLimits& limits, uint64_t id) {
  if (n < 1 || n > kMaxSegments || !start.matrix().allFinite()) return false;
  for (int i = 0; i < n; ++i)
    if (!targets[i].matrix().allFinite()) return false;
  n_ = n;
  id_ = id;
  Pose prev = start;
  double t = 0;
  for (int i = 0; i < n; ++i) {
    Segment& s = segs_[static_cast<std::size_t>(i)];
    s.p0 = prev.translation();
    s.p1 = targets[i].translation();
    s.q0 = Eigen::Quaterniond(prev.linear());
    s.q1 = Eigen::Quaterniond(targets[i].linear());
    if (s.q0.dot(s.q1) < 0) s.q1.coeffs() = -s.q1.coeffs();  // shortest way round
    const double angle = s.q0.angularDistance(s.q1);
    s.t0 = t;
    s.T = segmentDuration((s.p1 - s.p0).norm(), angle, limits);
    t += s.T;
    prev = targets[i];
  }
  return true;
}

Pose Trajectory::sample(double t_s) const {
  if (n_ == 0) return Pose::Identity();
  int i = 0;
  while (i + 1 < n_ && t_s >= segs_[static_cast<std::size_t>(i) + 1].t0) ++i;
  const Segment& s = segs_[static_cast<std::size_t>(i)];
  const double u = quintic((t_s - s.t0) / s.T);
  Pose p = Pose::Identity();
  p.translation() = s.p0 + u * (s.p1 - s.p0);
  p.linear() = s.q0.slerp(u, s.q1).toRotationMatrix();
  return p;
}

Pose Trajectory::endPose() const { return sample(duration() + 1.0); }
Pose Trajectory::waypoint(int i) const {
  const Segment& s = segs_[static_cast<std::size_t>(std::clamp(i, 0, kMaxSegments - 1))];
  Pose p = Pose::Identity();
  p.translation() = s.p1;
  p.linear() = s.q1.toRotationMatrix();
  return p;
}

Pose Trajectory::startPose() const { return sample(0.0); }

}  // namespace cell::rsi
