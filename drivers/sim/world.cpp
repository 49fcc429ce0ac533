#include "drivers/sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

namespace cell::sim {

const char* toString(ObjectKind k) {
  switch (k) {
    case ObjectKind::Pellet: return "pellet";
    case ObjectKind::StandingPellet: return "standing_pellet";
    case ObjectKind::BigPellet: return "big_pellet";
    case ObjectKind::Can: return "can";
    case ObjectKind::Tube: return "tube";
    case ObjectKind::Bottle: return "bottle";
  }
  return "?";
}

const char* toString(Material m) {
  switch (m) {
    case Material::DarkMatte: return "dark_matte";
    case Material::WhiteGlossy: return "white_glossy";
    case Material::Transparent: return "transparent";
  }
  return "?";
}

namespace {

// The meridian profile of a solid of revolution as a closed polyline in (rho, z):
// axis bottom -> rim points of every segment -> axis top.
std::vector<Eigen::Vector2d> meridian(const SimObject& o) {
  std::vector<Eigen::Vector2d> pts;
  pts.emplace_back(0.0, o.segments.front().z0);
  for (const auto& s : o.segments) {
    pts.emplace_back(s.r0, s.z0);
    pts.emplace_back(s.r1, s.z1);
  }
  pts.emplace_back(0.0, o.segments.back().z1);
  return pts;
}

}  // namespace

SimObject SimObject::cylinder(int id, ObjectKind kind, Material m, double radius, double length) {
  SimObject o;
  o.id = id;
  o.kind = kind;
  o.material = m;
  o.radius = radius;
  o.length = length;
  o.segments = {{-length / 2, length / 2, radius, radius}};
  return o;
}

SimObject SimObject::bottle(int id, Material m, double radius, double length, double neck_radius,
                            double shoulder_length, double neck_length) {
  SimObject o;
  o.id = id;
  o.kind = ObjectKind::Bottle;
  o.material = m;
  o.radius = radius;
  o.length = length;
  const double z_bottom = -length / 2;
  const double z_shoulder = length / 2 - neck_length - shoulder_length;
  const double z_neck = length / 2 - neck_length;
  o.segments = {{z_bottom, z_shoulder, radius, radius},
                {z_shoulder, z_neck, radius, neck_radius},
                {z_neck, length / 2, neck_radius, neck_radius}};
  return o;
}

double SimObject::boundingRadius() const { return std::hypot(radius, length / 2); }

double SimObject::radiusAt(double z) const {
  for (const auto& s : segments) {
    if (z >= s.z0 && z <= s.z1) {
      const double f = (s.z1 > s.z0) ? (z - s.z0) / (s.z1 - s.z0) : 0.0;
      return s.r0 + f * (s.r1 - s.r0);
    }
  }
  return -1.0;
}

bool SimObject::contains(const Eigen::Vector3d& p_B, double margin) const {
  const Eigen::Vector3d p = T_B_O.inverse() * p_B;
  const double zlo = segments.front().z0 - margin;
  const double zhi = segments.back().z1 + margin;
  if (p.z() < zlo || p.z() > zhi) return false;
  const double r = radiusAt(std::clamp(p.z(), segments.front().z0, segments.back().z1));
  return std::hypot(p.x(), p.y()) < r + margin;
}

double SimObject::surfaceDistance(const Eigen::Vector3d& p_B, Eigen::Vector3d* normal_B) const {
  // Exact for a solid of revolution: the distance in the meridian half-plane (rho, z) to the
  // profile polyline; inside when the point is inside the profile polygon.
  const Eigen::Vector3d p = T_B_O.inverse() * p_B;
  const double rho = std::hypot(p.x(), p.y());
  const Eigen::Vector2d q(rho, p.z());
  const auto poly = meridian(*this);
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector2d best_dir(0, 1);
  Eigen::Vector2d best_foot(0, 0);
  std::size_t best_edge = 0;
  for (std::size_t i = 0; i + 1 < poly.size(); ++i) {
    const Eigen::Vector2d a = poly[i];
    const Eigen::Vector2d b = poly[i + 1];
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    if (len2 < 1e-18) continue;
    const double s = std::clamp((q - a).dot(ab) / len2, 0.0, 1.0);
    const Eigen::Vector2d c = a + s * ab;
    const double d = (q - c).norm();
    if (d < best) {
      best = d;
      best_edge = i;
      best_foot = c;
    }
  }
  const bool inside = p.z() > segments.front().z0 && p.z() < segments.back().z1 &&
                      rho < radiusAt(p.z());
  if (best > 1e-9) {
    best_dir = (q - best_foot) / best;
    if (inside) best_dir = -best_dir;  // (q - c) points inward for an inside point
  } else {
    // On the surface: the outward normal of the edge (the polygon runs counter-clockwise).
    const Eigen::Vector2d ab = poly[best_edge + 1] - poly[best_edge];
    best_dir = Eigen::Vector2d(ab.y(), -ab.x()).normalized();
  }
  if (normal_B) {
    const Eigen::Vector3d radial =
        rho > 1e-12 ? Eigen::Vector3d(p.x() / rho, p.y() / rho, 0) : Eigen::Vector3d::UnitX();
    const Eigen::Vector3d n_O = (best_dir.x() * radial + best_dir.y() * Eigen::Vector3d::UnitZ()).normalized();
    *normal_B = T_B_O.linear() * n_O;
  }
  return inside ? -best : best;
}

std::vector<Eigen::Vector3d> SimObject::surfaceSamples(double spacing) const {
  std::vector<Eigen::Vector3d> out;
  const auto poly = meridian(*this);
  for (std::size_t i = 0; i + 1 < poly.size(); ++i) {
    const Eigen::Vector2d a = poly[i];
    const Eigen::Vector2d b = poly[i + 1];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing)));
    for (int k = 0; k < steps; ++k) {
      const Eigen::Vector2d q = a + (b - a) * (static_cast<double>(k) / steps);
      const int n_ang = std::max(1, static_cast<int>(std::ceil(2 * kPi * q.x() / spacing)));
      for (int j = 0; j < n_ang; ++j) {
        const double ang = 2 * kPi * j / n_ang;
        out.emplace_back(q.x() * std::cos(ang), q.x() * std::sin(ang), q.y());
      }
    }
  }
  out.emplace_back(0, 0, poly.back().y());
  return out;
}

bool intersectObject(const SimObject& obj, const Eigen::Vector3d& o_B, const Eigen::Vector3d& d_B,
                     double t_min, double t_max, double& t_out, Eigen::Vector3d& n_B) {
  // Bounding sphere rejection first: most rays miss most objects.
  const Eigen::Vector3d oc = o_B - obj.T_B_O.translation();
  const double br = obj.boundingRadius();
  const double b_s = oc.dot(d_B);
  const double c_s = oc.squaredNorm() - br * br;
  if (c_s > 0 && b_s > 0) return false;
  if (b_s * b_s - c_s < 0) return false;

  const Eigen::Matrix3d Rt = obj.T_B_O.linear().transpose();
  const Eigen::Vector3d o = Rt * oc;
  const Eigen::Vector3d d = Rt * d_B;
  double best = t_max;
  Eigen::Vector3d best_n(0, 0, 0);
  bool found = false;
  auto consider = [&](double t, const Eigen::Vector3d& n) {
    if (t > t_min && t < best) {
      best = t;
      best_n = n;
      found = true;
    }
  };
  for (const auto& s : obj.segments) {
    // Side: x^2 + y^2 = (a + k z)^2 with k the radius slope and a the radius at z = 0.
    const double k = (s.r1 - s.r0) / (s.z1 - s.z0);
    const double a = s.r0 - k * s.z0;
    const double rz = a + k * o.z();
    const double A = d.x() * d.x() + d.y() * d.y() - k * k * d.z() * d.z();
    const double B = 2 * (o.x() * d.x() + o.y() * d.y() - k * d.z() * rz);
    const double C = o.x() * o.x() + o.y() * o.y() - rz * rz;
    double roots[2];
    int nroots = 0;
    if (std::abs(A) < 1e-14) {
      if (std::abs(B) > 1e-14) roots[nroots++] = -C / B;
    } else {
      const double disc = B * B - 4 * A * C;
      if (disc >= 0) {
        const double sq = std::sqrt(disc);
        roots[nroots++] = (-B - sq) / (2 * A);
        roots[nroots++] = (-B + sq) / (2 * A);
      }
    }
    for (int i = 0; i < nroots; ++i) {
      const double t = roots[i];
      const Eigen::Vector3d p = o + t * d;
      if (p.z() < s.z0 || p.z() > s.z1) continue;
      const double rho_z = a + k * p.z();
      if (rho_z < 0) continue;  // the mirrored nappe of a cone
      consider(t, Eigen::Vector3d(p.x(), p.y(), -rho_z * k).normalized());
    }
  }
  // End caps (discs) at both ends of the profile.
  const double caps_z[2] = {obj.segments.front().z0, obj.segments.back().z1};
  const double caps_r[2] = {obj.segments.front().r0, obj.segments.back().r1};
  if (std::abs(d.z()) > 1e-14) {
    for (int c = 0; c < 2; ++c) {
      const double t = (caps_z[c] - o.z()) / d.z();
      const Eigen::Vector3d p = o + t * d;
      if (p.x() * p.x() + p.y() * p.y() <= caps_r[c] * caps_r[c]) {
        consider(t, Eigen::Vector3d(0, 0, c == 0 ? -1.0 : 1.0));
      }
    }
  }
  if (!found) return false;
  t_out = best;
  n_B = obj.T_B_O.linear() * best_n;
  return true;
}

bool intersectBox(const Box& box, const Eigen::Vector3d& o_B, const Eigen::Vector3d& d_B,
                  double t_min, double t_max, double& t_out, Eigen::Vector3d& n_B) {
  // Slab method in the box frame.
  const Eigen::Matrix3d Rt = box.T_B_box.linear().transpose();
  const Eigen::Vector3d o = Rt * (o_B - box.T_B_box.translation());
  const Eigen::Vector3d d = Rt * d_B;
  double t0 = -std::numeric_limits<double>::infinity();
  double t1 = std::numeric_limits<double>::infinity();
  int axis0 = 0;
  double sign0 = 1;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(d[i]) < 1e-14) {
      if (o[i] < -box.half[i] || o[i] > box.half[i]) return false;
      continue;
    }
    double ta = (-box.half[i] - o[i]) / d[i];
    double tb = (box.half[i] - o[i]) / d[i];
    double s = -1;
    if (ta > tb) {
      std::swap(ta, tb);
      s = 1;
    }
    if (ta > t0) {
      t0 = ta;
      axis0 = i;
      sign0 = s;
    }
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  if (t0 <= t_min || t0 >= t_max) return false;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  n[axis0] = sign0;
  t_out = t0;
  n_B = box.T_B_box.linear() * n;
  return true;
}

World::World(const BinGeometry& bin, double floor_albedo, double wall_albedo)
    : bin_(bin), T_B_bin_(bin.T_B_bin.pose()), floor_albedo_(floor_albedo), wall_albedo_(wall_albedo) {
  const double lx = bin.inner_size_m[0];
  const double ly = bin.inner_size_m[1];
  const double th = bin.wall_thickness_m;
  const double h = bin.wall_height_m;
  auto wall = [&](double cx, double cy, double hx, double hy) {
    Box b;
    b.T_B_box = T_B_bin_ * Eigen::Translation3d(cx, cy, h / 2);
    b.half = {hx, hy, h / 2};
    walls_.push_back(b);
  };
  wall(+(lx / 2 + th / 2), 0, th / 2, ly / 2 + th);
  wall(-(lx / 2 + th / 2), 0, th / 2, ly / 2 + th);
  wall(0, +(ly / 2 + th / 2), lx / 2, th / 2);
  wall(0, -(ly / 2 + th / 2), lx / 2, th / 2);
}

int World::presentCount() const {
  return static_cast<int>(std::count_if(objects_.begin(), objects_.end(),
                                        [](const SimObject& o) { return o.present; }));
}

bool World::raycast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max,
                    Hit& hit, int skip, const std::vector<int>* candidates) const {
  double best = t_max;
  bool found = false;
  double t;
  Eigen::Vector3d n;
  auto test_object = [&](int i) {
    const SimObject& obj = objects_[i];
    if (!obj.present || i == skip) return;
    if (intersectObject(obj, o, d, t_min, best, t, n)) {
      best = t;
      hit.n = n;
      hit.object = i;
      hit.albedo = albedoOf(obj.material);
      found = true;
    }
  };
  if (candidates) {
    for (int i : *candidates) test_object(i);
  } else {
    for (int i = 0; i < static_cast<int>(objects_.size()); ++i) test_object(i);
  }
  for (const Box& w : walls_) {
    if (intersectBox(w, o, d, t_min, best, t, n)) {
      best = t;
      hit.n = n;
      hit.object = -2;
      hit.albedo = wall_albedo_;
      found = true;
    }
  }
  // The inner floor and the table around the bin share the plane z_bin = 0.
  const Eigen::Vector3d up = T_B_bin_.linear().col(2);
  const double denom = up.dot(d);
  if (denom < -1e-12) {
    const double tf = up.dot(T_B_bin_.translation() - o) / denom;
    if (tf > t_min && tf < best) {
      best = tf;
      hit.n = up;
      hit.object = -1;
      hit.albedo = floor_albedo_;
      found = true;
    }
  }
  if (!found) return false;
  hit.t = best;
  hit.p = o + best * d;
  return true;
}

bool World::collides(const SimObject& obj, int self_index, double margin) const {
  const std::vector<Eigen::Vector3d> samples = obj.surfaceSamples(0.004);
  const Pose T_bin_O = T_B_bin_.inverse() * obj.T_B_O;
  const double lx = bin_.inner_size_m[0] / 2;
  const double ly = bin_.inner_size_m[1] / 2;
  for (const auto& s : samples) {
    const Eigen::Vector3d p = T_bin_O * s;
    if (p.z() < -margin || std::abs(p.x()) > lx + margin || std::abs(p.y()) > ly + margin) return true;
  }
  for (int i = 0; i < static_cast<int>(objects_.size()); ++i) {
    const SimObject& other = objects_[i];
    if (i == self_index || !other.present) continue;
    const double dc = (other.T_B_O.translation() - obj.T_B_O.translation()).norm();
    if (dc > other.boundingRadius() + obj.boundingRadius() + margin) continue;
    for (const auto& s : samples) {
      if (other.contains(obj.T_B_O * s, -margin)) return true;
    }
    for (const auto& s : other.surfaceSamples(0.004)) {
      if (obj.contains(other.T_B_O * s, -margin)) return true;
    }
  }
  return false;
}

std::string World::truthJson() const {
  nlohmann::json j;
  j["bin"] = {{"T_B_bin_xyz_m", bin_.T_B_bin.xyz_m},
              {"T_B_bin_abc_deg", bin_.T_B_bin.abc_deg},
              {"inner_size_m", bin_.inner_size_m},
              {"wall_height_m", bin_.wall_height_m}};
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : objects_) {
    const Eigen::Vector3d c = o.T_B_O.translation();
    const Eigen::Vector3d a = o.axis();
    objs.push_back({{"id", o.id},
                    {"kind", toString(o.kind)},
                    {"material", toString(o.material)},
                    {"present", o.present},
                    {"radius_m", o.radius},
                    {"length_m", o.length},
                    {"centre_m", {c.x(), c.y(), c.z()}},
                    {"axis", {a.x(), a.y(), a.z()}}});
  }
  j["objects"] = objs;
  return j.dump(1);
}

}  // namespace cell::sim
