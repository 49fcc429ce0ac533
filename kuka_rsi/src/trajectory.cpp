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

Profile Profile::make(double v, double a, double j) {
  Profile p;
  p.j = j;
  p.u = peakSpeed(1.0, v, a, j);
  double d = 0;
  rampTo(p.u, a, j, p.ta, d);
  if (p.u * j >= a * a) {
    p.ap = a;
    p.tj = a / j;
  } else {
    p.tj = 0.5 * p.ta;
    p.ap = j * p.tj;
  }
  p.tc = std::max(0.0, 1.0 - 2 * d) / p.u;
  return p;
}

double Profile::rampPos(double t) const {
  const double tc2 = std::max(0.0, ta - 2 * tj);  // constant acceleration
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
  if (t <= ta) return rampPos(t);
  const double d = 0.5 * u * ta;
  if (t <= ta + tc) return d + u * (t - ta);
  return 1.0 - rampPos(T - t);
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
  // Blended where that is faster than stopping at each (a sharp corner's lowered
  // acceleration can cost more than the stop saves).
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
  // A corner's two segments add their accelerations: lower both by the corner's angle
  // (|a1 - a2| <= 2 a sin(phi / 2) for two of size a), translation and rotation alike.
  std::array<double, kMaxSegments> factor;
  factor.fill(1.0);
  std::array<bool, kMaxSegments> via{};
  for (int i = 0; i + 1 < n; ++i) via[static_cast<std::size_t>(i)] = use_via && options && options[i].via;
  auto cornerFactor = [&](int i) {
    const Segment& a = segs_[static_cast<std::size_t>(i)];
    const Segment& b = segs_[static_cast<std::size_t>(i) + 1];
    auto one = [](const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
      if (x.norm() < 1e-9 || y.norm() < 1e-9) return 1.0;
      const double c = std::clamp(x.normalized().dot(y.normalized()), -1.0, 1.0);
      const double s = 2.0 * std::sin(0.5 * std::acos(c));
      return s > 1.0 ? 1.0 / s : 1.0;
    };
    const Eigen::Vector3d ra = a.q0 * (a.angle * a.axis), rb = b.q0 * (b.angle * b.axis);  // turns in B
    return std::min(one(a.p1 - a.p0, b.p1 - b.p0), one(ra, rb));
  };
  for (int i = 0; i + 1 < n; ++i)
    if (via[static_cast<std::size_t>(i)]) {
      const double f = cornerFactor(i);
      factor[static_cast<std::size_t>(i)] = std::min(factor[static_cast<std::size_t>(i)], f);
      factor[static_cast<std::size_t>(i) + 1] = std::min(factor[static_cast<std::size_t>(i) + 1], f);
    }
  for (int i = 0; i < n; ++i) {
    Segment& s = segs_[static_cast<std::size_t>(i)];
    const double L = (s.p1 - s.p0).norm(), deg = rad2deg(s.angle), f = factor[static_cast<std::size_t>(i)];
    const double cap = options && options[i].cap_mps > 0 ? std::min(options[i].cap_mps, limits.max_velocity_mps)
                                                         : limits.max_velocity_mps;
    double v = std::min(perUnit(cap, L), perUnit(limits.max_angular_velocity_dps, deg));
    double a = f * std::min(perUnit(limits.max_acceleration_mps2, L), perUnit(limits.max_angular_acceleration_dps2, deg));
    double j = f * std::min(perUnit(limits.max_jerk_mps3, L), perUnit(limits.max_angular_jerk_dps3, deg));
    if (L < 1e-9 && deg < 1e-9) v = 1e3, a = 1e7, j = 1e11;  // nothing to do: one millisecond
    s.prof = Profile::make(v, a, j);
  }
  // Overlaps: the next segment starts as this one begins to decelerate, never more than half
  // of either; shortened where the sampled sum would exceed a limit.
  std::array<double, kMaxSegments> overlap{};
  for (int i = 0; i + 1 < n; ++i) {
    if (!via[static_cast<std::size_t>(i)]) continue;
    const Profile& a = segs_[static_cast<std::size_t>(i)].prof;
    const Profile& b = segs_[static_cast<std::size_t>(i) + 1].prof;
    overlap[static_cast<std::size_t>(i)] = straightOverlap(i, std::min({a.ta, b.ta, 0.5 * a.duration(), 0.5 * b.duration()}), options);
  }
  place(overlap.data());
  bool blended = false;
  for (int i = 0; i + 1 < n; ++i) blended = blended || overlap[static_cast<std::size_t>(i)] > 0;
  for (int round = 0; blended && round < 12; ++round) {
    double at = 0;
    if (worstExcess(limits, at) <= 1.0) break;
    // The corner whose overlap holds the worst moment gives way.
    bool found = false;
    for (int i = 0; i + 1 < n; ++i) {
      const Segment& a = segs_[static_cast<std::size_t>(i)];
      const Segment& b = segs_[static_cast<std::size_t>(i) + 1];
      if (overlap[static_cast<std::size_t>(i)] > 0 && at >= b.t0 - 2e-3 && at <= a.t0 + a.prof.duration() + 2e-3) {
        overlap[static_cast<std::size_t>(i)] = round >= 10 ? 0.0 : 0.5 * overlap[static_cast<std::size_t>(i)];
        found = true;
      }
    }
    if (!found) break;  // a single segment's own profile: within the limits by construction
    place(overlap.data());
  }
  }

double Trajectory::straightOverlap(int i, double overlap, const SegmentOptions* options) const {
  // The overlap at corner i rounds segment i after u_a(T_a - overlap) of it and segment i + 1
  // before u_b(overlap) of it: the largest overlap (both fractions are monotone in it) that
  // leaves segment i's head and segment i + 1's tail on their lines.
  if (!options || overlap <= 0) return overlap;
  const Segment& a = segs_[static_cast<std::size_t>(i)];
  const Segment& b = segs_[static_cast<std::size_t>(i) + 1];
  const SegmentOptions& oa = options[i];
  const SegmentOptions& ob = options[i + 1];
  if (oa.straight_tail_m > 0 || ob.straight_head_m > 0) return 0.0;
  if (!(oa.straight_head_m > 0) && !(ob.straight_tail_m > 0)) return overlap;
  const double La = (a.p1 - a.p0).norm(), Lb = (b.p1 - b.p0).norm();
  auto keeps = [&](double ov) {
    const bool head = !(oa.straight_head_m > 0) || a.prof.pos(a.prof.duration() - ov) * La >= oa.straight_head_m;
    const bool tail = !(ob.straight_tail_m > 0) || (1.0 - b.prof.pos(ov)) * Lb >= ob.straight_tail_m;
    return head && tail;
  };
  if (keeps(overlap)) return overlap;
  if (!keeps(0.0)) return 0.0;
  double lo = 0, hi = overlap;
  for (int k = 0; k < 40; ++k) {
    const double mid = 0.5 * (lo + hi);
    (keeps(mid) ? lo : hi) = mid;
  }
  return lo;
}

void Trajectory::place(const double* overlap) {
  double t = 0, stops = 0;
  for (int i = 0; i < n_; ++i) {
    Segment& s = segs_[static_cast<std::size_t>(i)];
    if (i > 0) t -= overlap[i - 1];
    s.t0 = t;
    t += s.prof.duration();
    stops += s.prof.duration();
  }
  duration_ = t;
  blended_s_ = stops - t;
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
