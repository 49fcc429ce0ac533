#include "controller/reachability.h"

#include <algorithm>
#include <cmath>
#include <limits>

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

std::vector<std::vector<CapStep>> axisSpeedSteps(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                                                 const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps,
                                                 double step_m) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  std::vector<std::vector<CapStep>> out(flange_targets.size());
  rsi::IkStatus status{};
  rsi::Joints last{};
  std::size_t seg = 0;
  double done = 0;  // of the segment's length, in metres
  walkIk(k, from_pose, from, flange_targets, step_m, status, last,
         [&](std::size_t w, const rsi::Joints& q, const rsi::Joints& next, double ds) {
           if (w != seg) {
             seg = w;
             done = 0;
           }
           done += ds;
           double t_need = 0;  // the time the slowest axis needs for this step
           for (std::size_t i = 0; i < 6; ++i) t_need = std::max(t_need, std::abs(next[i] - q[i]) / max_speed_dps[i]);
           out[w].push_back({done, ds > 1e-6 && t_need > 0 ? ds / t_need : kNone});
           return true;
         });
  // The step ends as fractions of each segment's length.
  for (auto& steps : out) {
    const double len = steps.empty() ? 0 : steps.back().s_end;
    for (auto& st : steps) st.s_end = len > 0 ? st.s_end / len : 1.0;
  }
  return out;
}

double axisSpeedCap(const rsi::Kinematics& k, const Pose& from_pose, const rsi::Joints& from,
                    const std::vector<Pose>& flange_targets, const rsi::Joints& max_speed_dps, double step_m,
                    std::vector<double>* per_segment) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  double cap = kNone;
  if (per_segment) per_segment->assign(flange_targets.size(), kNone);
  const auto steps = axisSpeedSteps(k, from_pose, from, flange_targets, max_speed_dps, step_m);
  for (std::size_t w = 0; w < steps.size(); ++w)
    for (const CapStep& st : steps[w]) {
      cap = std::min(cap, st.cap_mps);
      if (per_segment) (*per_segment)[w] = std::min((*per_segment)[w], st.cap_mps);
    }
  return cap;
}

namespace {

/// One segment cut in up to three: [0, a) fast, [a, b] slow, (b, 1] fast (fractions).
struct Cut {
  std::size_t segment = 0;
  double a = 0, b = 1;
  double v_before = 0, v_slow = 0, v_after = 0;  // m/s, each at most the limit
  double saved_s = 0;
};

/// The best cut of one segment of length len, or saved_s 0 when none is worth making.
Cut bestCut(std::size_t w, double len, const std::vector<CapStep>& steps, const MotionLimits& lim, double pad) {
  Cut best;
  best.segment = w;
  const double vmax = lim.max_velocity_mps, acc = lim.max_acceleration_mps2, jerk = lim.max_jerk_mps3;
  constexpr double kMinPiece = 0.03;  // m: shorter outer pieces go with the slow one
  if (len < 3 * kMinPiece || steps.size() < 3) return best;
  double cmin = std::numeric_limits<double>::infinity();
  for (const CapStep& st : steps) cmin = std::min(cmin, st.cap_mps);
  const double v_slow = std::min(cmin, vmax);
  if (!(v_slow > 0) || v_slow > 0.8 * vmax) return best;
  const double whole = len / v_slow;
  // The slowest over [s0, s1] of the steps that overlap it.
  auto capOver = [&](double s0, double s1) {
    double c = vmax;
    double prev = 0;
    for (const CapStep& st : steps) {
      if (st.s_end > s0 && prev < s1) c = std::min(c, st.cap_mps);
      prev = st.s_end;
    }
    return c;
  };
  // How far past a cut the speed of the piece before it still adds to the slow one's: the slow
  // piece starts while the fast one ramps down (and ramps down while the next one starts), so
  // for about the fast one's ramp time, plus a centimetre.
  auto rampM = [&](double v) { return pad * (v_slow * (v / acc + acc / jerk) + 0.01); };
  for (double f : {1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0}) {
    const double thr = cmin * f;
    int first = -1, last = -1;
    for (int i = 0; i < static_cast<int>(steps.size()); ++i)
      if (steps[static_cast<std::size_t>(i)].cap_mps < thr) {
        if (first < 0) first = i;
        last = i;
      }
    if (first < 0) continue;
    double a = first > 0 ? steps[static_cast<std::size_t>(first) - 1].s_end : 0.0;
    double b = steps[static_cast<std::size_t>(last)].s_end;
    // Widen by the speed change the pieces around it need; the outer caps are what is left.
    double va = capOver(0, a), vb = capOver(b, 1);
    for (int round = 0; round < 2; ++round) {
      const double a2 = std::max(0.0, a - rampM(va) / len), b2 = std::min(1.0, b + rampM(vb) / len);
      va = a2 > 0 ? capOver(0, a2) : vmax;
      vb = b2 < 1 ? capOver(b2, 1) : vmax;
      if (round == 1) {
        a = a2;
        b = b2;
      }
    }
    if (a * len < kMinPiece) a = 0;
    if ((1 - b) * len < kMinPiece) b = 1;
    if (a == 0 && b == 1) continue;
    const double la = a * len, ls = (b - a) * len, lb = (1 - b) * len;
    double t = ls / v_slow;
    if (a > 0) t += la / va + 0.5 * (va - v_slow) / acc;
    if (b < 1) t += lb / vb + 0.5 * (vb - v_slow) / acc;
    const double saved = whole - t;
    if (saved > 0.2 * whole && saved > best.saved_s) {
      best.a = a;
      best.b = b;
      best.v_before = va;
      best.v_slow = v_slow;
      best.v_after = vb;
      best.saved_s = saved;
    }
  }
  return best;
}

}  // namespace

SlowSplit splitSlowStretches(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options,
                             const std::vector<std::vector<CapStep>>& steps, const MotionLimits& limits, double pad,
                             int max_targets) {
  SlowSplit out;
  out.targets = targets;
  out.options = options;
  if (options.size() != targets.size() || steps.size() != targets.size()) return out;
  std::vector<Cut> cuts;
  Pose prev = start;
  for (std::size_t w = 0; w < targets.size(); ++w) {
    const double len = (targets[w].translation() - prev.translation()).norm();
    const Cut c = bestCut(w, len, steps[w], limits, pad);
    if (c.saved_s > 0) cuts.push_back(c);
    prev = targets[w];
  }
  // The most time saved first, while there is room for the targets a cut adds.
  std::sort(cuts.begin(), cuts.end(), [](const Cut& x, const Cut& y) { return x.saved_s > y.saved_s; });
  int room = max_targets - static_cast<int>(targets.size());
  std::vector<Cut> taken;
  for (const Cut& c : cuts) {
    const int adds = (c.a > 0 ? 1 : 0) + (c.b < 1 ? 1 : 0);
    if (adds > room) continue;
    room -= adds;
    taken.push_back(c);
  }
  if (taken.empty()) return out;
  std::sort(taken.begin(), taken.end(), [](const Cut& x, const Cut& y) { return x.segment < y.segment; });
  const double vmax = limits.max_velocity_mps;
  auto capOpt = [&](double v) { return v < vmax ? v : 0.0; };
  out.targets.clear();
  out.options.clear();
  prev = start;
  std::size_t next_cut = 0;
  for (std::size_t w = 0; w < targets.size(); ++w) {
    const rsi::SegmentOptions& o = options[w];
    if (next_cut < taken.size() && taken[next_cut].segment == w) {
      const Cut& c = taken[next_cut++];
      struct Piece {
        double s_end, v;
      };
      std::vector<Piece> pieces;
      if (c.a > 0) pieces.push_back({c.a, c.v_before});
      pieces.push_back({c.b, c.v_slow});
      if (c.b < 1) pieces.push_back({1.0, c.v_after});
      for (std::size_t p = 0; p < pieces.size(); ++p) {
        rsi::SegmentOptions po = o;
        const bool first = p == 0, last = p + 1 == pieces.size();
        po.cap_mps = capOpt(pieces[p].v);
        po.via = last ? o.via : true;
        po.straight_head_m = first ? o.straight_head_m : 0.0;
        po.straight_tail_m = last ? o.straight_tail_m : 0.0;
        out.targets.push_back(last ? targets[w] : interpolate(prev, targets[w], pieces[p].s_end));
        out.options.push_back(po);
        ++out.added;
      }
      --out.added;  // the segment's own target
    } else {
      out.targets.push_back(targets[w]);
      out.options.push_back(o);
    }
    prev = targets[w];
  }
  return out;
}

double worstAxisRate(const rsi::Kinematics& k, const rsi::Trajectory& t, const rsi::Joints& from,
                     const rsi::Joints& max_speed_dps, double dt_s) {
  rsi::Joints q = from;
  double worst = 0;
  const double dur = t.duration();
  double before = 0;
  for (double ts = dt_s; before < dur; ts += dt_s) {
    const double at = std::min(ts, dur), dt = at - before;
    rsi::Joints next{};
    if (k.inverse(t.sample(at), q, next) != rsi::IkStatus::Ok) return std::numeric_limits<double>::infinity();
    if (dt > 0.25 * dt_s)  // not the tail end of the last sample: its rate is noise
      for (std::size_t i = 0; i < 6; ++i) worst = std::max(worst, std::abs(next[i] - q[i]) / dt / max_speed_dps[i]);
    q = next;
    before = at;
  }
  return worst;
}

}  // namespace cell
