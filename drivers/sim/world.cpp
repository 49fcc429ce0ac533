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
    case Material::Metal: return "metal";
  }
  return "?";
}

namespace {

// Outward unit normal of the outline edge a -> b in (rho, z) (the outline runs counter-clockwise).
Eigen::Vector2d edgeNormal(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return Eigen::Vector2d(b.y() - a.y(), a.x() - b.x()).normalized();
}

bool onAxis(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() <= 0 && b.x() <= 0; }

// Even-odd test of q in the closed outline.
bool insideOutline(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& q) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[j];
    if ((a.y() > q.y()) != (b.y() > q.y())) {
      const double x = a.x() + (q.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      if (q.x() < x) in = !in;
    }
  }
  return in;
}

}  // namespace

SimObject SimObject::revolve(int id, ObjectKind kind, Material m, double radius,
                             std::vector<Eigen::Vector2d> outline) {
  SimObject o;
  o.id = id;
  o.kind = kind;
  o.material = m;
  o.radius = radius;
  o.outline = std::move(outline);
  double zlo = 1e9, zhi = -1e9;
  for (const auto& p : o.outline) {
    zlo = std::min(zlo, p.y());
    zhi = std::max(zhi, p.y());
    o.bound_radius = std::max(o.bound_radius, p.norm());
  }
  o.length = zhi - zlo;
  return o;
}

SimObject SimObject::cylinder(int id, ObjectKind kind, Material m, double r, double length,
                              const ShapeDetail& sd) {
  const double h = length / 2;
  std::vector<Eigen::Vector2d> pts;
  if (sd.wall_m > 0) {  // open tube: the wall's cross-section
    const double ri = std::max(1e-4, r - sd.wall_m);
    pts = {{ri, -h}, {r, -h}, {r, h}, {ri, h}};
  } else if (sd.rim_bead_m > 0 || sd.lid_recess_m > 0 || sd.dome_m > 0) {  // can
    const double b = sd.rim_bead_m;
    const double band = std::min(0.004, length / 8);  // axial extent of a rolled rim
    const double inset = std::min(r / 2, 0.0012 + b);  // the lid's edge inside the rim
    const double recess = std::min(sd.lid_recess_m, length / 4);
    const double dome = std::min(sd.dome_m, length / 4);
    pts = {{0, -h + dome},        {r - inset, -h},           {r, -h},
           {r + b, -h + band / 3}, {r + b, -h + 2 * band / 3}, {r, -h + band},
           {r, h - band},         {r + b, h - 2 * band / 3}, {r + b, h - band / 3},
           {r, h},                {r - inset, h},            {r - inset - 0.0005, h - recess},
           {0, h - recess}};
  } else if (sd.chamfer_m > 0) {  // pellet with chamfered edges
    const double c = std::min(sd.chamfer_m, std::min(r, h) / 2);
    pts = {{0, -h}, {r - c, -h}, {r, -h + c}, {r, h - c}, {r - c, h}, {0, h}};
  } else {
    pts = {{0, -h}, {r, -h}, {r, h}, {0, h}};
  }
  return revolve(id, kind, m, r, std::move(pts));
}

SimObject SimObject::bottle(int id, Material m, double radius, double length, double neck_radius,
                            double shoulder_length, double neck_length) {
  const double z_bottom = -length / 2;
  const double z_shoulder = length / 2 - neck_length - shoulder_length;
  const double z_neck = length / 2 - neck_length;
  return revolve(id, ObjectKind::Bottle, m, radius,
                 {{0, z_bottom},
                  {radius, z_bottom},
                  {radius, z_shoulder},
                  {neck_radius, z_neck},
                  {neck_radius, length / 2},
                  {0, length / 2}});
}

bool SimObject::contains(const Eigen::Vector3d& p_B, double margin) const {
  const Eigen::Vector3d oc = p_B - T_B_O.translation();
  if (oc.squaredNorm() > (bound_radius + std::max(0.0, margin)) * (bound_radius + std::max(0.0, margin))) return false;
  return surfaceDistance(p_B) < margin;
}

double SimObject::surfaceDistance(const Eigen::Vector3d& p_B, Eigen::Vector3d* normal_B) const {
  // Exact for a solid of revolution: the distance in the meridian half-plane (rho, z) to the
  // outline's surface edges; inside when the point is inside the outline polygon.
  const Eigen::Vector3d p = T_B_O.inverse() * p_B;
  const double rho = std::hypot(p.x(), p.y());
  const Eigen::Vector2d q(rho, p.z());
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector2d best_foot(0, 0);
  std::size_t best_edge = 0;
  const std::size_t n = outline.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = outline[i];
    const Eigen::Vector2d& b = outline[(i + 1) % n];
    if (onAxis(a, b)) continue;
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
  const bool inside = insideOutline(outline, q);
  if (normal_B) {
    Eigen::Vector2d dir;
    if (best > 1e-9) {
      dir = (q - best_foot) / best;
      if (inside) dir = -dir;  // (q - c) points inward for an inside point
    } else {
      dir = edgeNormal(outline[best_edge], outline[(best_edge + 1) % n]);
    }
    const Eigen::Vector3d radial =
        rho > 1e-12 ? Eigen::Vector3d(p.x() / rho, p.y() / rho, 0) : Eigen::Vector3d::UnitX();
    *normal_B = T_B_O.linear() * (dir.x() * radial + dir.y() * Eigen::Vector3d::UnitZ()).normalized();
  }
  return inside ? -best : best;
}

std::vector<Eigen::Vector3d> SimObject::surfaceSamples(double spacing) const {
  std::vector<Eigen::Vector3d> out;
  const std::size_t n = outline.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = outline[i];
    const Eigen::Vector2d& b = outline[(i + 1) % n];
    if (onAxis(a, b)) continue;
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing)));
    // The edge's end is sampled by the next edge, or here when the next is on the axis.
    const bool last = onAxis(b, outline[(i + 2) % n]);
    for (int k = 0; k < steps + (last ? 1 : 0); ++k) {
      const Eigen::Vector2d q = a + (b - a) * (static_cast<double>(k) / steps);
      const int n_ang = std::max(1, static_cast<int>(std::ceil(2 * kPi * q.x() / spacing)));
      for (int j = 0; j < n_ang; ++j) {
        const double ang = 2 * kPi * j / n_ang;
        out.emplace_back(q.x() * std::cos(ang), q.x() * std::sin(ang), q.y());
      }
    }
  }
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
  auto consider = [&](double t, const Eigen::Vector3d& p, const Eigen::Vector2d& n2) {
    if (t <= t_min || t >= best) return;
    const double rho = std::hypot(p.x(), p.y());
    const Eigen::Vector3d radial = rho > 1e-12 ? Eigen::Vector3d(p.x() / rho, p.y() / rho, 0) : Eigen::Vector3d::UnitX();
    best = t;
    best_n = n2.x() * radial + n2.y() * Eigen::Vector3d::UnitZ();
    found = true;
  };
  const std::size_t n = obj.outline.size();
  for (std::size_t e = 0; e < n; ++e) {
    const Eigen::Vector2d& a = obj.outline[e];
    const Eigen::Vector2d& b = obj.outline[(e + 1) % n];
    if (onAxis(a, b)) continue;
    const Eigen::Vector2d n2 = edgeNormal(a, b);
    if (std::abs(b.y() - a.y()) < 1e-15) {
      // A flat ring (or disc) at z = a.z between the two radii.
      if (std::abs(d.z()) < 1e-14) continue;
      const double t = (a.y() - o.z()) / d.z();
      const Eigen::Vector3d p = o + t * d;
      const double r2 = p.x() * p.x() + p.y() * p.y();
      const double lo = std::min(a.x(), b.x()), hi = std::max(a.x(), b.x());
      if (r2 >= lo * lo && r2 <= hi * hi) consider(t, p, n2);
      continue;
    }
    // A cone frustum: x^2 + y^2 = (c + k z)^2 with k the radius slope, z between the ends.
    const double k = (b.x() - a.x()) / (b.y() - a.y());
    const double c = a.x() - k * a.y();
    const double zlo = std::min(a.y(), b.y()), zhi = std::max(a.y(), b.y());
    const double rz = c + k * o.z();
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
      const Eigen::Vector3d p = o + roots[i] * d;
      if (p.z() < zlo || p.z() > zhi) continue;
      if (c + k * p.z() < 0) continue;  // the mirrored nappe of a cone
      consider(roots[i], p, n2);
    }
  }
  if (!found) return false;
  t_out = best;
  n_B = obj.T_B_O.linear() * best_n.normalized();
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

void World::moveBin(const Pose& T_B_bin) {
  const Pose D = T_B_bin * T_B_bin_.inverse();
  for (Box& w : walls_) w.T_B_box = D * w.T_B_box;
  for (SimObject& o : objects_) o.T_B_O = D * o.T_B_O;
  T_B_bin_ = T_B_bin;
  bin_.T_B_bin = PoseConfig::of(T_B_bin);
}

void World::addSphere(const Eigen::Vector3d& centre_B, double radius, double post_half_m) {
  SphereFixture f;
  f.centre = centre_B;
  f.radius = radius;
  // The post stands on the table (the plane z_bin = 0) and ends inside the sphere.
  const Eigen::Vector3d up = T_B_bin_.linear().col(2);
  const double height = up.dot(centre_B - T_B_bin_.translation());
  const double top = std::max(0.0, height - 0.5 * radius);
  f.post.T_B_box = Pose::Identity();
  f.post.T_B_box.linear() = T_B_bin_.linear();
  f.post.T_B_box.translation() = centre_B - up * (height - top / 2);
  f.post.half = {post_half_m, post_half_m, top / 2};
  spheres_.push_back(f);
}

bool intersectSphere(const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& o_B,
                     const Eigen::Vector3d& d_B, double t_min, double t_max, double& t, Eigen::Vector3d& n_B) {
  const Eigen::Vector3d oc = o_B - centre;
  const double b = oc.dot(d_B);
  const double disc = b * b - (oc.squaredNorm() - radius * radius);
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  for (double cand : {-b - s, -b + s}) {
    if (cand > t_min && cand < t_max) {
      t = cand;
      n_B = (oc + cand * d_B) / radius;
      return true;
    }
  }
  return false;
}

int World::presentCount() const {
  return static_cast<int>(std::count_if(objects_.begin(), objects_.end(),
                                        [](const SimObject& o) { return o.present; }));
}

namespace {

/// The mean of the square wave s(x) = +1 on [2k, 2k+1), -1 on [2k+1, 2k+2) over [a, b].
double squareWaveMean(double a, double b) {
  auto integral = [](double x) {  // a triangle wave: the integral of s from 0
    const double m = x - 2 * std::floor(x / 2);
    return m < 1 ? m : 2 - m;
  };
  return b - a > 1e-12 ? (integral(b) - integral(a)) / (b - a) : (std::fmod(std::floor(a), 2.0) == 0 ? 1.0 : -1.0);
}

}  // namespace

bool World::raycast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max,
                    Hit& hit, int skip, const std::vector<int>* candidates, double pixel_rad) const {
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
  auto fixture_hit = [&] {
    best = t;
    hit.n = n;
    hit.object = kFixtureHit;
    hit.albedo = wall_albedo_;
    found = true;
  };
  for (const SphereFixture& f : spheres_) {
    if (intersectSphere(f.centre, f.radius, o, d, t_min, best, t, n)) fixture_hit();
    if (f.post.half.z() > 0 && intersectBox(f.post, o, d, t_min, best, t, n)) fixture_hit();
  }
  for (const BoardFixture& b : boards_) {
    // The board's face: the plane z = 0 of its frame, seen from its front.
    const Eigen::Vector3d nz = b.T_B_board.linear().col(2);
    const double den = nz.dot(d);
    if (den >= -1e-12) continue;
    const double tb = nz.dot(b.T_B_board.translation() - o) / den;
    if (!(tb > t_min && tb < best)) continue;
    const Eigen::Vector3d q = b.T_B_board.inverse() * (o + tb * d);
    // Squares from -1 to corners (one row and column of squares beyond the outer corners), a
    // white margin of one square around them.
    const double u = q.x() / b.square, v = q.y() / b.square;
    if (u < -2 || v < -2 || u > b.corners_x + 1 || v > b.corners_y + 1) continue;
    const bool inner = u >= -1 && v >= -1 && u < b.corners_x && v < b.corners_y;
    // Dark where floor(u) + floor(v) is even: (1 + s(u) s(v)) / 2 with the square wave s, whose
    // mean over the pixel's footprint (a square of the pixel's size on the board, slanted views
    // aside) is separable.
    double dark = 0;
    if (inner) {
      const double h = 0.5 * pixel_rad * tb / b.square / std::max(0.2, -den);
      dark = 0.5 * (1 + squareWaveMean(u - h, u + h) * squareWaveMean(v - h, v + h));
    }
    best = tb;
    hit.n = nz;
    hit.object = kFixtureHit;
    hit.albedo = 0.85 + (0.04 - 0.85) * dark;
    found = true;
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
