#include "kuka_rsi/trajectory.h"

#include <algorithm>
#include <cmath>

namespace cell::rsi {
namespace {

// The ramp from rest to speed u under acceleration a and jerk j: its duration and distance.
void rampTo(double u, double a, double j, double& t, double& d) {
  t = u * j >= a * a ? u / a + a / j : 2.0 * std::sqrt(u / j);
  d = 0.5 * u * t;
}

// The peak speed of the fastest rest-to-rest motion over distance L (at most v).
double peakSpeed(double L, double v, double a, double j) {
  double t = 0, d = 0;
  rampTo(v, a, j, t, d);
  if (2 * d <= L) return v;
  double lo = 0, hi = v;
  for (int i = 0; i < 80; ++i) {
    const double u = 0.5 * (lo + hi);
    rampTo(u, a, j, t, d);
    (2 * d > L ? hi : lo) = u;
  }
  return lo;
}

double fastest(double L, double v, double a, double j) {
  if (L <= 0) return 0;
  const double u = peakSpeed(L, v, a, j);
  double t = 0, d = 0;
  rampTo(u, a, j, t, d);
  return 2 * t + std::max(0.0, L - 2 * d) / u;
}

// Normalised limit: a bound `lim` on a quantity of which the segment needs `amount` (the
// parameter s runs 0 -> 1); no bound when the amount is nil.
double perUnit(double lim, double amount) { return amount > 1e-12 ? lim / amount : 1e12; }

}  // namespace

SpeedRamp SpeedRamp::make(double a, double j) {
  SpeedRamp r;
  r.j = j;
  if (a * a <= j) {  // reaches g' = a: jerk, constant, jerk
    r.ap = a;
    r.tj = a / j;
    r.ta = 1.0 / a + a / j;
  } else {  // jerk up and down only
    r.tj = 1.0 / std::sqrt(j);
    r.ta = 2 * r.tj;
    r.ap = j * r.tj;
  }
  return r;
}

double SpeedRamp::pos(double t) const {
  const double tc2 = std::max(0.0, ta - 2 * tj);  // constant rate of change
  const double v1 = 0.5 * j * tj * tj, p1 = j * tj * tj * tj / 6.0;
  if (t < tj) return j * t * t * t / 6.0;
  if (t < tj + tc2) {
    const double r = t - tj;
    return p1 + v1 * r + 0.5 * ap * r * r;
  }
  const double v2 = v1 + ap * tc2, p2 = p1 + v1 * tc2 + 0.5 * ap * tc2 * tc2;
  const double r = std::min(t, ta) - tj - tc2;
  return p2 + v2 * r + 0.5 * ap * r * r - j * r * r * r / 6.0;
}

double Profile::pos(double t) const {
  const double T = duration();
  if (!(t > 0)) return 0.0;
  if (t >= T) return 1.0;
  if (t <= up.ta) return u * up.pos(t);
  if (t <= up.ta + tc) return u * (0.5 * up.ta + (t - up.ta));
  const double r = t - up.ta - tc;
  return std::min(1.0, u * (0.5 * up.ta + tc + r - down.pos(r)));
}

double Trajectory::fastestDuration(double length_m, double angle_rad, const MotionLimits& l, double speed_cap_mps) {
  const double v = speed_cap_mps > 0 ? std::min(speed_cap_mps, l.max_velocity_mps) : l.max_velocity_mps;
  const double tt = fastest(length_m, v, l.max_acceleration_mps2, l.max_jerk_mps3);
  const double tr = fastest(rad2deg(angle_rad), l.max_angular_velocity_dps, l.max_angular_acceleration_dps2, l.max_angular_jerk_dps3);
  return std::max(tt, tr);
}

bool Trajectory::build(const Pose& start, const Pose* targets, int n, const MotionLimits& limits, uint64_t id,
                       const SegmentOptions* options) {
  if (n < 1 || n > kMaxSegments || !start.matrix().allFinite()) return false;
  for (int i = 0; i < n; ++i)
    if (!targets[i].matrix().allFinite()) return false;
  n_ = n;
  id_ = id;
  Pose prev = start;
  for (int i = 0; i < n; ++i) {
    Segment& s = segs_[static_cast<std::size_t>(i)];
    s.p0 = prev.translation();
    s.p1 = targets[i].translation();
    s.q0 = Eigen::Quaterniond(prev.linear()).normalized();
    s.q1 = Eigen::Quaterniond(targets[i].linear()).normalized();
    if (s.q0.dot(s.q1) < 0) s.q1.coeffs() = -s.q1.coeffs();  // shortest way round
    const Eigen::AngleAxisd turn(s.q0.conjugate() * s.q1);
    s.angle = turn.angle();
    s.axis = s.angle > 1e-12 ? turn.axis() : Eigen::Vector3d::UnitZ();
    prev = targets[i];
  }
  // Blended where that is faster than stopping at each (a short segment between two corners
  // may have to go slower than it would between two stops).
  bool any_via = false;
  for (int i = 0; i + 1 < n; ++i) any_via = any_via || (options && options[i].via);
  if (!any_via) {
    plan(limits, options, false);
    if (std::isfinite(duration_)) return true;
    n_ = 0;
    return false;
  }
  plan(limits, options, false);
  const double stopping = duration_;
  if (!std::isfinite(stopping)) {  // limits or lengths beyond what a double can time
    n_ = 0;
    return false;
  }
  if (!(stopping <= 600.0)) return true;  // blends are checked by sampling: not beyond ten minutes
  plan(limits, options, true);
  if (duration_ >= stopping) plan(limits, options, false);
  return true;
}

void Trajectory::plan(const MotionLimits& limits, const SegmentOptions* options, bool use_via) {
  const int n = n_;
  // A corner is blended at a via whose two sides are not straight up to it.
  std::array<bool, kMaxSegments> blend{};
  for (int i = 0; i + 1 < n; ++i)
    blend[static_cast<std::size_t>(i)] = use_via && options && options[i].via && !(options[i].straight_tail_m > 0) &&
                                         !(options[i + 1].straight_head_m > 0);
  for (int round = 0; round <= n; ++round) {
    if (!solve(limits, options, blend)) {
      blend.fill(false);
      solve(limits, options, blend);  // stopping at each: every segment on its own, settles at once
    }
    if (std::none_of(blend.begin(), blend.begin() + std::max(0, n - 1), [](bool b) { return b; })) return;
    double at = 0;
    if (worstExcess(limits, at) <= 1.0) return;
    // The corner whose ramp holds the worst moment stops.
    bool found = false;
    for (int i = 0; i + 1 < n; ++i)
      if (blend[static_cast<std::size_t>(i)] && at >= segs_[static_cast<std::size_t>(i) + 1].t0 - 2e-3 &&
          at <= segmentEnd(i) + 2e-3) {
        blend[static_cast<std::size_t>(i)] = false;
        found = true;
      }
    if (!found) return;  // a segment's own ramps: within the limits by construction
  }
}

bool Trajectory::solve(const MotionLimits& l, const SegmentOptions* options, const std::array<bool, kMaxSegments>& blend) {
  const int n = n_;
  // Per segment: its displacement and turn (degrees, in B) for the whole parameter, and the
  // fastest rate its speed cap and the angular speed allow.
  std::array<Eigen::Vector3d, kMaxSegments> dp, dw;
  std::array<double, kMaxSegments> rate{}, head{}, tail{};
  for (int i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    const Segment& s = segs_[k];
    dp[k] = s.p1 - s.p0;
    dw[k] = s.q0 * (rad2deg(s.angle) * s.axis);
    const double L = dp[k].norm(), deg = rad2deg(s.angle);
    const double cap = options && options[i].cap_mps > 0 ? std::min(options[i].cap_mps, l.max_velocity_mps) : l.max_velocity_mps;
    rate[k] = std::min(perUnit(cap, L), perUnit(l.max_angular_velocity_dps, deg));
    if (L < 1e-9 && deg < 1e-9) rate[k] = 1e3;  // nothing to do: about a millisecond
    // The straight head and tail as fractions of the parameter (a ramp at that end stays off them).
    head[k] = options && options[i].straight_head_m > 0 && L > 0 ? options[i].straight_head_m / L : 0.0;
    tail[k] = options && options[i].straight_tail_m > 0 && L > 0 ? options[i].straight_tail_m / L : 0.0;
  }
  // A ramp that changes the velocity by dv (m/s) and the angular velocity by dwv (deg/s).
  auto rampFor = [&](const Eigen::Vector3d& dv, const Eigen::Vector3d& dwv) {
    const double v = dv.norm(), w = dwv.norm();
    const double a = std::min({perUnit(l.max_acceleration_mps2, v), perUnit(l.max_angular_acceleration_dps2, w), 1e7});
    const double j = std::min({perUnit(l.max_jerk_mps3, v), perUnit(l.max_angular_jerk_dps3, w), 1e11});
    return SpeedRamp::make(a, j);
  };
  auto upRamp = [&](int i, double r) {
    const std::size_t k = static_cast<std::size_t>(i);
    if (i > 0 && blend[k - 1]) return rampFor(r * dp[k] - rate[k - 1] * dp[k - 1], r * dw[k] - rate[k - 1] * dw[k - 1]);
    return rampFor(r * dp[k], r * dw[k]);
  };
  auto downRamp = [&](int i, double r) {
    const std::size_t k = static_cast<std::size_t>(i);
    if (i + 1 < n && blend[k]) return rampFor(rate[k + 1] * dp[k + 1] - r * dp[k], rate[k + 1] * dw[k + 1] - r * dw[k]);
    return rampFor(r * dp[k], r * dw[k]);
  };
  // Segment i at rate r has room for its ramps (each covers r ta / 2 of the parameter), and a
  // blended ramp stays off a straight head or tail.
  auto fits = [&](int i, double r) {
    const std::size_t k = static_cast<std::size_t>(i);
    const double U = upRamp(i, r).ta, W = downRamp(i, r).ta;
    if (r * (U + W) > 2.0) return false;
    if (i > 0 && blend[k - 1] && r * U > 2.0 * (1.0 - tail[k])) return false;
    if (i + 1 < n && blend[k] && r * W > 2.0 * (1.0 - head[k])) return false;
    return true;
  };
  // Slower only where a segment has no room: a slower segment changes its corners' ramps, so
  // its neighbours are looked at again, until none needs to give way.
  bool settled = false;
  for (int sweep = 0; sweep < 100 && !settled; ++sweep) {
    settled = true;
    for (int i = 0; i < n; ++i) {
      const std::size_t k = static_cast<std::size_t>(i);
      if (fits(i, rate[k])) continue;
      double lo = 0, hi = rate[k];
      for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        (fits(i, mid) ? lo : hi) = mid;
      }
      // Between corners, a little inside, so that a neighbour's small change does not undo it.
      const bool alone = !(i > 0 && blend[k - 1]) && !(i + 1 < n && blend[k]);
      rate[k] = alone ? lo : 0.999 * lo;
      settled = false;
    }
  }
  for (int i = 0; i < n; ++i)
    if (!(rate[static_cast<std::size_t>(i)] > 0) || !fits(i, rate[static_cast<std::size_t>(i)])) return false;
  double t = 0;
  blended_s_ = 0;
  for (int i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    Profile& p = segs_[k].prof;
    p.u = rate[k];
    p.up = upRamp(i, rate[k]);
    p.down = downRamp(i, rate[k]);
    p.tc = std::max(0.0, 1.0 / p.u - 0.5 * (p.up.ta + p.down.ta));
    if (i > 0 && blend[k - 1]) {
      t -= p.up.ta;  // starts as the one before ramps down
      blended_s_ += p.up.ta;
    }
    segs_[k].t0 = t;
    t += p.duration();
  }
  duration_ = t;
  return std::isfinite(duration_);
}

double Trajectory::worstExcess(const MotionLimits& l, double& at_s) const {
  // Finite differences of the sampled sum, every millisecond (velocity, acceleration and jerk
  // of the position and of the orientation).
  constexpr double dt = 1e-3;
  const int steps = static_cast<int>(std::ceil(duration_ / dt));
  double worst = 0;
  Eigen::Vector3d p_prev = sample(0).translation(), v_prev(0, 0, 0), a_prev(0, 0, 0);
  Eigen::Quaterniond q_prev(sample(0).linear());
  Eigen::Vector3d w_prev(0, 0, 0), wa_prev(0, 0, 0);
  for (int k = 1; k <= steps + 3; ++k) {
    const Pose P = sample(k * dt);
    const Eigen::Vector3d p = P.translation();
    const Eigen::Quaterniond q(P.linear());
    const Eigen::Vector3d v = (p - p_prev) / dt, a = (v - v_prev) / dt, j = (a - a_prev) / dt;
    Eigen::Quaterniond dq = q * q_prev.conjugate();
    if (dq.w() < 0) dq.coeffs() = -dq.coeffs();
    const Eigen::AngleAxisd aa(dq);
    const Eigen::Vector3d w = rad2deg(aa.angle()) / dt * aa.axis(), wa = (w - w_prev) / dt, wj = (wa - wa_prev) / dt;
    // The first differences start from rest; jerk needs two samples of history.
    double e = std::max({v.norm() / l.max_velocity_mps, w.norm() / l.max_angular_velocity_dps,
                         a.norm() / l.max_acceleration_mps2, wa.norm() / l.max_angular_acceleration_dps2});
    if (k >= 3) e = std::max({e, j.norm() / l.max_jerk_mps3, wj.norm() / l.max_angular_jerk_dps3});
    // Margins for the differences' own error (a sampled jerk step is smeared over a sample).
    e /= 1.02;
    if (e > worst) {
      worst = e;
      at_s = k * dt;
    }
    p_prev = p;
    v_prev = v;
    a_prev = a;
    q_prev = q;
    w_prev = w;
    wa_prev = wa;
  }
  return worst;
}

Pose Trajectory::sample(double t_s) const {
  if (n_ == 0) return Pose::Identity();
  // The first segment not yet finished, and the next one if it has begun (overlaps never
  // exceed half a segment, so at most two move at once).
  int k = 0;
  while (k + 1 < n_ && t_s >= segs_[static_cast<std::size_t>(k)].t0 + segs_[static_cast<std::size_t>(k)].prof.duration()) ++k;
  const Segment& s = segs_[static_cast<std::size_t>(k)];
  const double u = s.prof.pos(t_s - s.t0);
  Eigen::Vector3d p = s.p0 + u * (s.p1 - s.p0);
  Eigen::Quaterniond q = s.q0 * Eigen::Quaterniond(Eigen::AngleAxisd(u * s.angle, s.axis));
  if (k + 1 < n_ && t_s > segs_[static_cast<std::size_t>(k) + 1].t0) {
    const Segment& b = segs_[static_cast<std::size_t>(k) + 1];
    const double w = b.prof.pos(t_s - b.t0);
    p += w * (b.p1 - b.p0);
    q = q * Eigen::Quaterniond(Eigen::AngleAxisd(w * b.angle, b.axis));
  }
  Pose out = Pose::Identity();
  out.translation() = p;
  out.linear() = q.normalized().toRotationMatrix();
  return out;
}

Pose Trajectory::endPose() const {
  if (n_ == 0) return Pose::Identity();
  return waypoint(n_ - 1);
}

Pose Trajectory::waypoint(int i) const {
  const Segment& s = segs_[static_cast<std::size_t>(std::clamp(i, 0, kMaxSegments - 1))];
  Pose p = Pose::Identity();
  p.translation() = s.p1;
  p.linear() = s.q1.toRotationMatrix();
  return p;
}

Pose Trajectory::startPose() const { return sample(0.0); }

}  // namespace cell::rsi
