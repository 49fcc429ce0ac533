#include "controller/transit.h"

#include "controller/approachability.h"

#include <algorithm>
#include <cmath>

namespace cell {
namespace {

// The four walls as boxes in the bin frame: centre and half sizes.
struct Slab {
  Eigen::Vector3d c, half;
};

std::array<Slab, 4> slabs(const BinGeometry& bin) {
  const double hx = bin.inner_size_m[0] / 2, hy = bin.inner_size_m[1] / 2, t = bin.wall_thickness_m;
  const double hz = bin.wall_height_m / 2;
  return {Slab{{hx + t / 2, 0, hz}, {t / 2, hy + t, hz}}, Slab{{-hx - t / 2, 0, hz}, {t / 2, hy + t, hz}},
          Slab{{0, hy + t / 2, hz}, {hx + t, t / 2, hz}}, Slab{{0, -hy - t / 2, hz}, {hx + t, t / 2, hz}}};
}

double slabDistance(const Slab& s, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = (p - s.c).cwiseAbs() - s.half;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

// The smallest distance from the segment a..b (bin frame) to the walls, sampled every 4 mm.
double segmentClearance(const std::array<Slab, 4>& w, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  if (!a.allFinite() || !b.allFinite()) return -1e9;  // not a number: touches (fails closed)
  const int n = static_cast<int>(std::clamp(std::ceil((b - a).norm() / 0.004), 1.0, 10000.0));
  double best = 1e9;
  for (int i = 0; i <= n; ++i) {
    const Eigen::Vector3d p = a + (b - a) * (static_cast<double>(i) / n);
    for (const Slab& s : w) best = std::min(best, slabDistance(s, p));
  }
  return best;
}

}  // namespace

perception::Detection withHiddenEnds(const perception::Detection& d, const std::vector<Eigen::Vector3f>& points,
                                     const BinGeometry& bin, double max_extra_m) {
  if (d.kind != perception::DetectionKind::Cylinder) return d;
  const Eigen::Vector3d a = d.axis.normalized(), n = d.approach_normal.normalized();
  const double r = d.radius_m, half = 0.5 * std::max(d.length_m, 0.0);
  const Eigen::Vector3d c = d.centroid - r * n;
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d across = a.cross(z);
  if (!(across.norm() > 0.2) || !c.allFinite() || !(r > 0) || !(max_extra_m > 0) || !std::isfinite(half)) return d;
  across.normalize();
  const double rise = std::sqrt(std::max(0.0, 1.0 - a.z() * a.z()));  // the top's height above the axis, per radius
  const double tol = std::max(0.003, 0.15 * r);
  constexpr double kStep = 0.005;
  const int slabs = static_cast<int>(std::ceil(max_extra_m / kStep));
  // Per end and slab beyond it: points lower than the top would be, and all points.
  std::vector<int> lower(2 * static_cast<std::size_t>(slabs), 0), all(2 * static_cast<std::size_t>(slabs), 0);
  for (const Eigen::Vector3f& pf : points) {
    const Eigen::Vector3d w = pf.cast<double>() - c;
    const double t = w.dot(a), u = w.dot(across);
    if (!(std::abs(u) < 0.5 * r)) continue;
    const double beyond = std::abs(t) - half;
    if (!(beyond >= 0) || beyond >= slabs * kStep) continue;
    const std::size_t k = (t > 0 ? 0 : static_cast<std::size_t>(slabs)) + static_cast<std::size_t>(beyond / kStep);
    const double top = c.z() + t * a.z() + std::sqrt(r * r - u * u) * rise;
    ++all[k];
    if (pf.z() < top - tol) ++lower[k];
  }
  // Nor does it go on into a wall: a hidden end stays its radius and 5 mm inside the inner faces
  // (what was seen may lie closer).
  const Pose T_bin_B = bin.T_B_bin.pose().inverse();
  const double hx = bin.inner_size_m[0] / 2 - r - 0.005, hy = bin.inner_size_m[1] / 2 - r - 0.005;
  auto inside = [&](double t) {
    const Eigen::Vector3d p = T_bin_B * (c + t * a);
    return std::abs(p.x()) <= hx && std::abs(p.y()) <= hy;
  };
  double extra[2] = {0, 0};
  bool walled[2] = {false, false};
  for (int e = 0; e < 2; ++e) {
    const double sign = e == 0 ? 1.0 : -1.0;
    int k = 0;
    for (; k < slabs; ++k) {
      const std::size_t i = static_cast<std::size_t>(e * slabs + k);
      if (lower[i] >= 3 && 2 * lower[i] >= all[i]) break;  // it ends here
      if (!inside(sign * (half + (k + 1) * kStep))) {
        walled[e] = true;
        break;
      }
    }
    extra[e] = std::min(max_extra_m, k * kStep);
  }
  if (extra[0] == 0 && extra[1] == 0) return d;
  // heldPart takes a length a fifth longer (a tenth at each end): an end seen keeps that margin,
  // a hidden one ends where it was found to, so the length given is the capsule's over 1.2.
  const double margin = 0.1 * std::max(2 * half, 2 * r);
  double hi = half + std::max(extra[0], margin), lo = half + std::max(extra[1], margin);
  // heldPart takes at least a diameter (times 1.2): what that adds goes to an end that is not at
  // a wall (the one seen or hidden less), halves when both are.
  const double least = 2.4 * r - (hi + lo);
  if (least > 0) {
    if (walled[0] && walled[1]) {
      hi += 0.5 * least;
      lo += 0.5 * least;
    } else if (walled[0] || (!walled[1] && extra[0] >= extra[1])) {
      lo += least;
    } else {
      hi += least;
    }
  }
  perception::Detection out = d;
  out.length_m = (hi + lo) / 1.2;
  out.centroid = d.centroid + 0.5 * (hi - lo) * a;
  return out;
}

perception::Detection withNeck(const perception::Detection& held, const perception::Detection& neck, double neck_ratio) {
  const double r = held.radius_m;
  if (&held == &neck || !(r > 0) || !(neck.radius_m > 0) || !(neck.radius_m < neck_ratio * r) || !coaxialPiece(held, neck))
    return held;
  if (!std::isfinite(held.length_m) || !std::isfinite(neck.length_m)) return held;
  // heldPart's capsule of each: its middle and half length along the body's axis.
  const Eigen::Vector3d e = held.axis.normalized();
  const Eigen::Vector3d c = solidOf(held, 0.0).mid;
  const double tn = (solidOf(neck, 0.0).mid - c).dot(e);
  const double half = 0.6 * std::max(held.length_m, 2 * r), half_n = 0.6 * std::max(neck.length_m, 2 * neck.radius_m);
  const double lo_n = tn - half_n, hi_n = tn + half_n;
  // Beside an end, a shoulder's length (a diameter) apart at most; one within the body's own
  // span adds nothing.
  if (lo_n > half + 2 * r || hi_n < -half - 2 * r) return held;
  const double lo = std::min(-half, lo_n), hi = std::max(half, hi_n);
  if (lo >= -half && hi <= half) return held;
  perception::Detection out = held;
  out.centroid = c + 0.5 * (lo + hi) * e + r * held.approach_normal.normalized();
  out.length_m = std::max((hi - lo) / 1.2, 2 * r);  // heldPart takes it a fifth longer
  return out;
}

HeldPart heldPart(const perception::Detection& d, const Pose& T_B_T, const BinGeometry& bin, double margin_m,
                  double standing_radius_m) {
  HeldPart h;
  const Pose T_T_B = T_B_T.inverse();
  Eigen::Vector3d a_B, b_B;
  if (d.kind == perception::DetectionKind::TopFace) {
    // The face on top, the object below it down to the floor.
    const Eigen::Vector3d up = d.axis.z() >= 0 ? d.axis.normalized() : Eigen::Vector3d(-d.axis.normalized());
    const double floor_z = bin.T_B_bin.pose().translation().z();
    const double below = std::max(0.0, (d.centroid.z() - floor_z) / std::max(0.2, up.z()));
    a_B = d.centroid;
    b_B = d.centroid - below * up;
  } else {
    const Eigen::Vector3d centre = d.centroid - d.radius_m * d.approach_normal.normalized();
    const double half = 0.6 * std::max(d.length_m, 2 * d.radius_m);
    a_B = centre - half * d.axis.normalized();
    b_B = centre + half * d.axis.normalized();
  }
  h.a_T = T_T_B * a_B;
  h.b_T = T_T_B * b_B;
  h.radius = (d.kind == perception::DetectionKind::TopFace ? std::max(d.radius_m, standing_radius_m) : d.radius_m) + margin_m;
  return h;
}

double wallClearance(const Pose& T_B_T, const BinGeometry& bin, const GripperConfig& g, const HeldPart* held) {
  const auto w = slabs(bin);
  const Pose T_bin_T = bin.T_B_bin.pose().inverse() * T_B_T;
  const Eigen::Vector3d tip = T_bin_T.translation();
  const Eigen::Vector3d back = -T_bin_T.linear().col(2);
  double c = segmentClearance(w, tip, tip + g.rod_length_m * back) - g.rod_radius_m - g.clearance_m;
  if (held) {
    const double h = segmentClearance(w, T_bin_T * held->a_T, T_bin_T * held->b_T) - held->radius;
    c = std::isfinite(h) ? std::min(c, h) : -1e9;
  }
  return std::isfinite(c) ? c : -1e9;  // a pose or part that is not a number touches (fails closed)
}

bool wallCrossing(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const BinGeometry& bin, Eigen::Vector3d& at) {
  if (!a.allFinite() || !b.allFinite()) return false;
  const Pose T_bin_B = bin.T_B_bin.pose().inverse();
  const Eigen::Vector3d pa = T_bin_B * a, pb = T_bin_B * b;
  const double hx = 0.5 * (bin.inner_size_m[0] + bin.wall_thickness_m), hy = 0.5 * (bin.inner_size_m[1] + bin.wall_thickness_m);
  auto inside = [&](const Eigen::Vector3d& p) { return std::abs(p.x()) < hx && std::abs(p.y()) < hy; };
  const bool in_a = inside(pa);
  if (in_a == inside(pb)) return false;
  double lo = 0, hi = 1;  // inside(lerp(lo)) == in_a, inside(lerp(hi)) != in_a
  for (int k = 0; k < 50; ++k) {
    const double mid = 0.5 * (lo + hi);
    (inside(pa + mid * (pb - pa)) == in_a ? lo : hi) = mid;
  }
  at = a + 0.5 * (lo + hi) * (b - a);
  return true;
}

double segmentDistance(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& b0, const Eigen::Vector3d& b1) {
  // Closest points: the parameters of the infinite lines, clamped in turn to the segments.
  const Eigen::Vector3d d1 = a1 - a0, d2 = b1 - b0, r = a0 - b0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  if (a < 1e-18 && e < 1e-18) return r.norm();
  if (a < 1e-18) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e < 1e-18) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), den = a * e - b * b;
      s = den > 1e-18 ? std::clamp((b * f - c * e) / den, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) t = 0, s = std::clamp(-c / a, 0.0, 1.0);
      else if (t > 1) t = 1, s = std::clamp((b - c) / a, 0.0, 1.0);
    }
  }
  return (a0 + s * d1 - (b0 + t * d2)).norm();
}

double lowestPoint(const Pose& T_B_T, const HeldPart& held) {
  return std::min((T_B_T * held.a_T).z(), (T_B_T * held.b_T).z()) - held.radius;
}

namespace {
// Each pose of the tool path from `from` through `to`, sampled every step_m and 2 deg; stops
// when `f` returns true (then the sample's index), else -1.
template <class F>
int walkPath(const Pose& from, const std::vector<Pose>& to, double step_m, F&& f) {
  int k = 0;
  Pose a = from;
  for (std::size_t i = 0; i < to.size(); ++i) {
    const Pose& b = to[i];
    const Eigen::Quaterniond qa(a.linear()), qb(b.linear());
    const double turn = qa.angularDistance(qb);
    // At most 10,000 samples a segment; a segment that is not a number is one sample (which
    // then touches).
    const double want = std::max((b.translation() - a.translation()).norm() / step_m, rad2deg(turn) / 2.0);
    const int n = std::isfinite(want) ? static_cast<int>(std::clamp(std::ceil(want), 1.0, 10000.0)) : 1;
    for (int s = i == 0 ? 0 : 1; s <= n; ++s, ++k) {
      const double u = static_cast<double>(s) / n;
      Pose p = Pose::Identity();
      p.translation() = a.translation() + u * (b.translation() - a.translation());
      p.linear() = qa.slerp(u, qb).toRotationMatrix();
      if (f(p, i)) return k;
    }
    a = b;
  }
  return -1;
}
}  // namespace

double minWallClearance(const Pose& from, const std::vector<Pose>& to, const BinGeometry& bin, const GripperConfig& g,
                        const HeldPart* held, double step_m) {
  double c = 1e9;
  walkPath(from, to, step_m, [&](const Pose& p, std::size_t) {
    c = std::min(c, wallClearance(p, bin, g, held));
    return false;
  });
  return c;
}

int firstWallHit(const Pose& from, const std::vector<Pose>& to, const BinGeometry& bin, const GripperConfig& g,
                 const HeldPart* held, double step_m, std::string* why) {
  return walkPath(from, to, step_m, [&](const Pose& p, std::size_t i) {
    if (wallClearance(p, bin, g, held) >= 0) return false;
    if (why) {
      const Eigen::Vector3d t = p.translation();
      char buf[160];
      std::snprintf(buf, sizeof buf, "the %s would touch a bin wall on the way to waypoint %zu (cup at %.3f %.3f %.3f)",
                    held ? "held part or the rod" : "rod", i + 1, t.x(), t.y(), t.z());
      *why = buf;
    }
    return true;
  });
}

Pose safePoseOver(const Pose& above, double safe_z, double min_rise_m, double max_along_m, const BinGeometry& bin,
                  const GripperConfig& g) {
  const double rise = safe_z - above.translation().z();
  if (!(rise >= min_rise_m) || !std::isfinite(rise) || !above.matrix().allFinite()) return above;
  const Eigen::Vector3d z = above.linear().col(2);
  const double up = -z.z();  // the approach's slope: 1 straight down
  Pose safe = above;
  if (up > 1e-3 && rise / up <= max_along_m) {
    safe.translation() -= (rise / up) * z;
    if (firstWallHit(safe, {above}, bin, g, nullptr, 0.005) < 0) return safe;
    safe = above;
  }
  safe.translation().z() = safe_z;
  return safe;
}

}  // namespace cell
