#include "controller/approachability.h"

#include <cmath>

#include "controller/transit.h"
#include "perception/patch.h"

namespace cell {

namespace {

// Is p (frame B) on the detected object's own surface, within tol?
bool onTarget(const perception::Detection& d, const Eigen::Vector3d& p, double tol) {
  const Eigen::Vector3d a = d.axis.normalized();
  if (d.kind == perception::DetectionKind::Cylinder) {
    const Eigen::Vector3d w = p - (d.centroid - d.radius_m * d.approach_normal);
    return std::abs((w - w.dot(a) * a).norm() - d.radius_m) < tol;
  }
  // A top face: its disc (with a lid's rim), and the side of the body below it.
  const Eigen::Vector3d w = p - d.centroid;
  const double h = w.dot(a);
  const double rho = (w - h * a).norm();
  const double rim = d.recessed ? std::max(0.0, d.rim_height_m) : 0.0;
  if (h > -tol && h < rim + tol && rho < d.radius_m + tol) return true;
  return h < tol && std::abs(rho - d.radius_m) < tol;
}

// Does the rod (tip + s back, s in [s0, s1], back rising) pass below q within r across? The
// scanner sees surfaces from above, so what lies under a seen point is taken as solid: a rod
// that goes under it meets what the scan could not see (the side of a standing object beside
// the cup, the underside of one that overhangs it).
bool rodUnder(const Eigen::Vector3d& tip, const Eigen::Vector3d& back, double s0, double s1, double r,
              const Eigen::Vector3d& q) {
  const Eigen::Vector2d d = q.head<2>() - tip.head<2>();
  const Eigen::Vector2d b = back.head<2>();
  const double bb = b.squaredNorm();
  double lo = s0, hi = s1;
  if (bb < 1e-12) {
    if (d.squaredNorm() >= r * r) return false;
  } else {
    const double bd = b.dot(d);
    const double disc = bd * bd - bb * (d.squaredNorm() - r * r);
    if (!(disc > 0)) return false;
    const double root = std::sqrt(disc);
    lo = std::max(lo, (bd - root) / bb);
    hi = std::min(hi, (bd + root) / bb);
    if (!(lo <= hi)) return false;
  }
  // The rod rises along s: its lowest point in the window is where the window starts.
  return q.z() > tip.z() + lo * back.z();
}

}  // namespace

RodHit rodCollision(const Pose& T_B_T, const BinGeometry& bin, const GripperConfig& g,
                    const std::vector<Eigen::Vector3f>& points, double ignore_below_m,
                    const perception::Detection* target) {
  const Pose T_bin_B = bin.T_B_bin.pose().inverse();
  const Pose T_bin_T = T_bin_B * T_B_T;
  const Eigen::Vector3d tip = T_bin_T.translation();
  const Eigen::Vector3d back = -T_bin_T.linear().col(2);
  const double r = g.rod_radius_m + g.clearance_m;
  const double hx = bin.inner_size_m[0] / 2, hy = bin.inner_size_m[1] / 2;
  // Walls: the rod axis must keep r from every inner face wherever it is below the rim.
  for (double s = 0; s <= g.rod_length_m; s += 0.002) {
    const Eigen::Vector3d p = tip + s * back;
    if (p.z() > bin.wall_height_m + r) continue;
    if (std::abs(p.x()) > hx - r || std::abs(p.y()) > hy - r) return RodHit::Wall;
  }
  // Objects: scanned points inside the rod cylinder beyond the cup's own neighbourhood, and
  // (with a target) points of the others that the rod passes under, from the cup up.
  const Eigen::Vector3d tip_B = T_B_T.translation();
  const Eigen::Vector3d back_B = -T_B_T.linear().col(2);
  int inside = 0;
  for (const auto& pf : points) {
    const Eigen::Vector3d q = pf.cast<double>();
    const Eigen::Vector3d w = q - tip_B;
    const double s = w.dot(back_B);
    const bool across = s <= g.rod_length_m && (w - s * back_B).squaredNorm() < r * r;
    bool hit = across && s >= ignore_below_m;
    if (!hit && target && !onTarget(*target, q, g.clearance_m))
      hit = (across && s >= 0) || (back_B.z() > 0 && rodUnder(tip_B, back_B, 0.0, g.rod_length_m, r, q));
    if (hit && ++inside >= 3) return RodHit::Object;
  }
  return RodHit::None;
}

Solid solidOf(const perception::Detection& o, double floor_z) {
  Solid s;
  s.radius = o.radius_m;
  if (o.kind == perception::DetectionKind::Cylinder) {
    s.lying = true;
    s.u = o.axis.normalized();
    s.mid = o.centroid - o.radius_m * o.approach_normal.normalized();
    s.half = 0.5 * o.length_m;
  } else {
    const double bottom = std::min(o.centroid.z(), floor_z);
    s.mid = {o.centroid.x(), o.centroid.y(), 0.5 * (o.centroid.z() + bottom)};
    s.half = 0.5 * (o.centroid.z() - bottom);
  }
  return s;
}

namespace {
// How far q is outside the solid (0 inside): across its axis and along it.
double outsideBy(const Solid& s, const Eigen::Vector3d& q) {
  const Eigen::Vector3d w = q - s.mid;
  const double h = w.dot(s.u);
  const double radial = std::max(0.0, (w - h * s.u).norm() - s.radius);
  const double along = std::max(0.0, std::abs(h) - s.half);
  return std::hypot(radial, along);
}
}  // namespace

bool insideSolid(const Solid& s, const Eigen::Vector3d& q, double tol) { return outsideBy(s, q) <= tol; }

std::vector<Eigen::Vector3f> undersidePoints(const Solid& s, double step) {
  std::vector<Eigen::Vector3f> out;
  // A part this size is no object in a bin (a fit that is not a number, or runs away): no points
  // rather than a flood of them.
  constexpr double kLargestM = 2.0;
  if (!s.lying || !(step > 0) || !(s.radius > 0) || !(s.radius < kLargestM) || !(s.half >= 0) || !(s.half < kLargestM) ||
      !s.mid.allFinite() || !s.u.allFinite())
    return out;
  step = std::max(step, 1e-3);
  // Across the axis, level, and down from the axis in the plane of the two.
  Eigen::Vector3d side = s.u.cross(Eigen::Vector3d::UnitZ());
  if (side.norm() < 1e-6) return out;  // an axis straight up is no lying solid
  side.normalize();
  Eigen::Vector3d down = side.cross(s.u).normalized();
  if (down.z() > 0) down = -down;
  const int na = std::max(1, static_cast<int>(std::ceil(2 * s.half / step)));
  const int nc = std::max(1, static_cast<int>(std::ceil(2 * s.radius / step)));
  for (int i = 0; i <= na; ++i)
    for (int k = 0; k <= nc; ++k) {
      const double t = -s.half + 2 * s.half * i / na, c = -s.radius + 2 * s.radius * k / nc;
      const Eigen::Vector3d p = s.mid + t * s.u + c * side + std::sqrt(std::max(0.0, s.radius * s.radius - c * c)) * down;
      out.push_back(p.cast<float>());
    }
  return out;
}

bool rodMeetsBody(const Pose& T_B_T, const GripperConfig& g, const perception::Detection& o, double floor_z) {
  const Solid b = solidOf(o, floor_z);
  const double reach = g.rod_radius_m + g.clearance_m;
  const Eigen::Vector3d tip = T_B_T.translation(), back = -T_B_T.linear().col(2);
  // The capsule about the axis holds the cylinder: clear of it is clear (most bodies).
  if (!(segmentDistance(tip, tip + g.rod_length_m * back, b.mid - b.half * b.u, b.mid + b.half * b.u) < b.radius + reach))
    return false;
  for (double s = 0; s <= g.rod_length_m + 1e-9; s += 0.002)
    if (outsideBy(b, tip + s * back) < reach) return true;
  return false;
}

bool coaxialPiece(const perception::Detection& a, const perception::Detection& b) {
  if (a.kind != perception::DetectionKind::Cylinder || b.kind != perception::DetectionKind::Cylinder) return false;
  const Eigen::Vector3d au = a.axis.normalized();
  const Eigen::Vector3d w = solidOf(b, 0.0).mid - solidOf(a, 0.0).mid;
  return std::abs(b.axis.normalized().dot(au)) > std::cos(deg2rad(10.0)) && (w - w.dot(au) * au).norm() < 0.5 * a.radius_m;
}

std::vector<const perception::Detection*> bodiesBeside(const perception::Detection& t,
                                                       const std::vector<const perception::Detection*>& others) {
  std::vector<const perception::Detection*> out;
  for (const perception::Detection* o : others) {
    if (!o || o == &t || !o->graspable || (o->patch >= 0 && o->patch == t.patch)) continue;
    // A piece of the same object: coaxial, as thick.
    if (coaxialPiece(t, *o) && std::abs(o->radius_m - t.radius_m) < 0.25 * t.radius_m) continue;
    out.push_back(o);
  }
  return out;
}

std::optional<Approach> findApproach(const perception::Detection& d, const BinGeometry& bin, const GripperConfig& g,
                                     const ControllerConfig& c, const std::vector<Eigen::Vector3f>& points, RodHit* why,
                                     const std::function<bool(const Pose&)>& reachable,
                                     const std::vector<const perception::Detection*>& bodies) {
  const bool cylinder = d.kind == perception::DetectionKind::Cylinder;
  bool unreachable = false;
  const double floor_z = bin.T_B_bin.pose().translation().z();
  auto free = [&](const Pose& T, RodHit& h) {
    h = rodCollision(T, bin, g, points, 0.012, &d);
    for (std::size_t i = 0; h == RodHit::None && i < bodies.size(); ++i)
      if (rodMeetsBody(T, g, *bodies[i], floor_z)) h = RodHit::Object;
    if (h != RodHit::None) return false;
    if (reachable && !reachable(T)) {
      unreachable = true;
      return false;
    }
    return true;
  };
  const double limit = cylinder ? c.max_tilt_deg : c.max_face_tilt_deg;
  RodHit first = RodHit::None;
  // Cylinders: lean off the normal along the axis only when no tilt about the axis is free.
  std::vector<double> leans{0.0};
  if (cylinder)
    for (double l = c.tilt_step_deg; l <= c.max_off_normal_deg + 1e-9; l += c.tilt_step_deg) {
      leans.push_back(l);
      leans.push_back(-l);
    }
  if (cylinder && c.max_off_normal_deg > 0 && leans.size() == 1) {
    leans.push_back(c.max_off_normal_deg);
    leans.push_back(-c.max_off_normal_deg);
  }
  for (double lean : leans)
  for (double tilt = 0; tilt <= limit + 1e-9; tilt += c.tilt_step_deg) {
    for (int sign : {1, -1}) {
      if (tilt == 0 && sign < 0) continue;
      const double a = deg2rad(sign * tilt);
      Eigen::Vector3d normal, centroid;
      if (cylinder) {
        // Rotate the contact point and its normal about the cylinder axis.
        const Eigen::AngleAxisd rot(a, d.axis.normalized());
        const Eigen::Vector3d axis_pt = d.centroid - d.radius_m * d.approach_normal;
        normal = rot * d.approach_normal;
        centroid = axis_pt + d.radius_m * normal;
        if (lean != 0) {
          // The contact stays; the approach leans towards +-axis.
          const Eigen::Vector3d side = d.axis.normalized().cross(normal).normalized();
          normal = Eigen::AngleAxisd(deg2rad(lean), side) * normal;
        }
        if (normal.z() < 0.05) continue;  // never from below the horizon
      } else {
        // Tilt the approach about a horizontal axis; the contact point stays.
        const Eigen::Vector3d horiz = d.approach_normal.cross(Eigen::Vector3d::UnitZ()).norm() > 1e-6
                                          ? d.approach_normal.cross(Eigen::Vector3d::UnitZ()).normalized()
                                          : Eigen::Vector3d::UnitX();
        for (int axis_choice = 0; axis_choice < 2; ++axis_choice) {
          const Eigen::Vector3d ax = axis_choice == 0 ? horiz : d.approach_normal.cross(horiz).normalized();
          normal = Eigen::AngleAxisd(a, ax) * d.approach_normal;
          centroid = d.centroid;
          const Pose T = perception::approachPose(centroid, normal, d.axis);
          RodHit h = RodHit::None;
          if (free(T, h)) return Approach{T, tilt};
          if (first == RodHit::None) first = h;
          if (tilt == 0) break;
        }
        continue;
      }
      const Pose T = perception::approachPose(centroid, normal, d.axis);
      RodHit h = RodHit::None;
      if (free(T, h)) return Approach{T, std::hypot(tilt, lean)};
      if (first == RodHit::None) first = h;
    }
  }
  if (why) *why = first == RodHit::None && unreachable ? RodHit::Unreachable : first;
  return std::nullopt;
}

}  // namespace cell
