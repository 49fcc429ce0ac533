#include "drivers/sim/scene_generator.h"

#include <algorithm>
#include <cmath>

#include "common/rng.h"

namespace cell::sim {
namespace {

constexpr double kContactMargin = 0.0003;  // [m] tolerated overlap in the contact tests

Material pickMaterial(Rng& rng, bool metal) {
  const double u = rng.uniform();
  if (u < 0.45) return Material::DarkMatte;
  if (u < 0.75) return Material::WhiteGlossy;
  if (metal && u < 0.9) return Material::Metal;
  return Material::Transparent;
}

// `standing` is decided by the caller; with realistic shapes the objects get their details.
SimObject makeObject(const SimConfig& cfg, Rng& rng, int id, bool general, bool standing) {
  const bool real = cfg.realism.shapes;
  if (!general) {
    const bool big = rng.bernoulli(cfg.big_pellet_fraction);
    const double r = cfg.pellet_radius_m * (big ? 1.5 : 1.0);
    const ObjectKind kind =
        big ? ObjectKind::BigPellet : (standing ? ObjectKind::StandingPellet : ObjectKind::Pellet);
    ShapeDetail sd;
    if (real) sd.chamfer_m = rng.uniform(0.0003, 0.0008);
    return SimObject::cylinder(id, kind, Material::DarkMatte, r, cfg.pellet_length_m, sd);
  }
  const double u = rng.uniform();
  const Material m = pickMaterial(rng, real);
  if (u < 0.35) {  // can: short and wide
    const double r = rng.uniform(0.025, 0.045), len = rng.uniform(0.04, 0.14);
    ShapeDetail sd;
    if (real) {
      sd.rim_bead_m = rng.uniform(0.0004, 0.0008);
      sd.lid_recess_m = rng.uniform(0.002, 0.004);
      sd.dome_m = rng.uniform(0.004, 0.01);
    }
    return SimObject::cylinder(id, ObjectKind::Can, m, r, len, sd);
  }
  if (u < 0.7) {  // tube: long and thin
    const double r = rng.uniform(0.015, 0.025), len = rng.uniform(0.08, 0.25);
    ShapeDetail sd;
    if (real) sd.wall_m = rng.uniform(0.0015, 0.003);
    return SimObject::cylinder(id, ObjectKind::Tube, m, r, len, sd);
  }
  const double r = rng.uniform(0.025, 0.04);
  const double len = rng.uniform(0.15, 0.25);
  return SimObject::bottle(id, m, r, len, rng.uniform(0.009, 0.013), len * 0.15, len * 0.2);
}

// Lowest point of the object (in bin z) relative to its origin, for its current orientation.
double lowestOffset(const SimObject& o, const Pose& T_bin_O) {
  const Eigen::Vector3d a = T_bin_O.linear().col(2);
  const double s = std::sqrt(std::max(0.0, 1.0 - a.z() * a.z()));
  double low = 0;
  bool first = true;
  for (const auto& p : o.outline) {
    const double v = p.y() * a.z() - p.x() * s;
    low = first ? v : std::min(low, v);
    first = false;
  }
  return low;
}

}  // namespace

bool SceneGenerator::drop(World& world, int self) {
  SimObject& obj = world.objects()[self];
  const Pose T_B_bin = world.T_B_bin();
  Pose T_bin_O = T_B_bin.inverse() * obj.T_B_O;
  const double z_floor = -lowestOffset(obj, T_bin_O) + 1e-5;
  auto at = [&](double z) {
    T_bin_O.translation().z() = z;
    obj.T_B_O = T_B_bin * T_bin_O;
    return !world.collides(obj, self, kContactMargin);
  };
  if (at(z_floor)) return true;  // rests on the floor
  double lo = z_floor;
  double hi = world.bin().wall_height_m + 0.6;
  if (!at(hi)) return false;
  // Bisection for the lowest free height: lo collides, hi is free.
  while (hi - lo > 2e-4) {
    const double mid = 0.5 * (lo + hi);
    if (at(mid)) hi = mid;
    else lo = mid;
  }
  return at(hi);
}

int SceneGenerator::generate(World& world, uint64_t seed) const {
  Rng rng(seed);
  auto& objs = world.objects();
  objs.clear();
  const double lx = world.bin().inner_size_m[0] / 2;
  const double ly = world.bin().inner_size_m[1] / 2;
  const Pose T_B_bin = world.T_B_bin();
  int placed = 0;
  for (int n = 0; n < cfg_.objects; ++n) {
    const bool general = cfg_.mix == "general" || (cfg_.mix == "mixed" && (n % 2 == 1));
    // Standing: a chance per object, or each bin's exact share (the n-th object stands when
    // the running share falls behind).
    const bool standing = cfg_.realism.standing_quota
                              ? std::floor((n + 1) * cfg_.standing_fraction) > std::floor(n * cfg_.standing_fraction)
                              : rng.bernoulli(cfg_.standing_fraction);
    SimObject obj = makeObject(cfg_, rng, n, general, standing);
    bool ok = false;
    for (int attempt = 0; attempt < 40 && !ok; ++attempt) {
      // Orientation: standing (axis up, small tilt) or lying (axis horizontal with a tilt, as
      // an object lying across others would).
      const double yaw = rng.uniform(-kPi, kPi);
      const double tilt = standing ? rng.normal(0, deg2rad(2)) : rng.uniform(-deg2rad(15), deg2rad(15));
      Eigen::Matrix3d R;
      if (standing) {
        R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX());
      } else {
        R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
            Eigen::AngleAxisd(kPi / 2 + tilt, Eigen::Vector3d::UnitY());
      }
      // Horizontal half-extents of the footprint for this yaw.
      const double c = std::abs(std::cos(yaw));
      const double s = std::abs(std::sin(yaw));
      const double ex = standing ? obj.radius : c * obj.length / 2 + s * obj.radius;
      const double ey = standing ? obj.radius : s * obj.length / 2 + c * obj.radius;
      const double mx = std::max(0.0, lx - ex - 0.002);
      const double my = std::max(0.0, ly - ey - 0.002);
      Pose T_bin_O = Pose::Identity();
      T_bin_O.linear() = R;
      T_bin_O.translation() = Eigen::Vector3d(rng.uniform(-mx, mx), rng.uniform(-my, my), 0);
      obj.T_B_O = T_B_bin * T_bin_O;
      objs.push_back(obj);
      const int self = static_cast<int>(objs.size()) - 1;
      ok = drop(world, self);
      // A pile must stay inside the bin: objects resting above the rim are rejected.
      if (ok) {
        const Eigen::Vector3d centre = T_B_bin.inverse() * objs[self].T_B_O.translation();
        ok = centre.z() < world.bin().wall_height_m - obj.radius;
      }
      if (!ok) objs.pop_back();
    }
    if (ok) ++placed;
  }
  return placed;
}

}  // namespace cell::sim
