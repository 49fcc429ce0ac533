#include "controller/approachability.h"

#include <cmath>

#include "perception/patch.h"

namespace cell {

RodHit rodCollision(const Pose& T_B_T, const BinGeometry& bin, const GripperConfig& g,
                    const std::vector<Eigen::Vector3f>& points, double ignore_below_m) {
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
  // Objects: scanned points inside the rod cylinder, beyond the cup's own neighbourhood.
  const Eigen::Vector3d tip_B = T_B_T.translation();
  const Eigen::Vector3d back_B = -T_B_T.linear().col(2);
  int inside = 0;
  for (const auto& pf : points) {
    const Eigen::Vector3d w = pf.cast<double>() - tip_B;
    const double s = w.dot(back_B);
    if (s < ignore_below_m || s > g.rod_length_m) continue;
    if ((w - s * back_B).squaredNorm() < r * r && ++inside >= 3) return RodHit::Object;
  }
  return RodHit::None;
}

std::optional<Approach> findApproach(const perception::Detection& d, const BinGeometry& bin, const GripperConfig& g,
                                     const ControllerConfig& c, const std::vector<Eigen::Vector3f>& points, RodHit* why,
                                     const std::function<bool(const Pose&)>& reachable) {
  const bool cylinder = d.kind == perception::DetectionKind::Cylinder;
  bool unreachable = false;
  auto free = [&](const Pose& T, RodHit& h) {
    h = rodCollision(T, bin, g, points);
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
