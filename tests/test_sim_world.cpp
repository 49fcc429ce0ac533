#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>

#include "drivers/sim/grasp.h"
#include "drivers/sim/scene_generator.h"
#include "drivers/sim/sim_sensors.h"

using namespace cell;
using namespace cell::sim;

namespace {
SimObject uprightCylinder(double r, double l, const Eigen::Vector3d& c) {
  SimObject o = SimObject::cylinder(0, ObjectKind::Can, Material::DarkMatte, r, l);
  o.T_B_O = Pose::Identity();
  o.T_B_O.translation() = c;
  return o;
}
}  // namespace

TEST_CASE("Ray-cylinder intersection matches the analytic distance") {
  // Cylinder axis along z through (0, 0, 0), r = 0.05: a ray along +x from x = -1 at height
  // 0 hits at x = -0.05 (t = 0.95); at y offset h the hit is at x = -sqrt(r^2 - h^2).
  const SimObject o = uprightCylinder(0.05, 0.2, {0, 0, 0});
  double t;
  Eigen::Vector3d n;
  REQUIRE(intersectObject(o, {-1, 0, 0}, {1, 0, 0}, 0, 10, t, n));
  CHECK(t == Approx(0.95).margin(1e-12));
  CHECK((n - Eigen::Vector3d(-1, 0, 0)).norm() < 1e-12);
  for (double h : {0.0, 0.01, 0.03, 0.049}) {
    REQUIRE(intersectObject(o, {-1, h, 0.05}, {1, 0, 0}, 0, 10, t, n));
    CHECK(t == Approx(1.0 - std::sqrt(0.05 * 0.05 - h * h)).margin(1e-12));
  }
  CHECK_FALSE(intersectObject(o, {-1, 0.051, 0}, {1, 0, 0}, 0, 10, t, n));
  // From above: hits the top cap at z = 0.1.
  REQUIRE(intersectObject(o, {0.01, 0.02, 1}, {0, 0, -1}, 0, 10, t, n));
  CHECK(t == Approx(0.9).margin(1e-12));
  CHECK(n.z() == Approx(1.0));
  // Above the cap height, the ray passes.
  CHECK_FALSE(intersectObject(o, {-1, 0, 0.101}, {1, 0, 0}, 0, 10, t, n));
  // Oblique ray onto a tilted cylinder: compare with a dense march along the ray.
  SimObject tilted = o;
  tilted.T_B_O.linear() = rotationFromAbc(0.3, 0.7, -0.2);
  const Eigen::Vector3d orig(0.3, -0.2, 0.4);
  const Eigen::Vector3d dir = (Eigen::Vector3d(0, 0.01, 0) - orig).normalized();
  REQUIRE(intersectObject(tilted, orig, dir, 0, 10, t, n));
  double march = 0;
  while (!tilted.contains(orig + march * dir)) march += 1e-6;
  CHECK(t == Approx(march).margin(2e-6));
  CHECK(std::abs(tilted.surfaceDistance(orig + t * dir)) < 1e-9);
}

TEST_CASE("Ray-cone segment and plane intersections") {
  // A frustum from r = 0.04 at z = -0.05 to r = 0.01 at z = 0.05: at z = 0 the radius is 0.025.
  SimObject b = SimObject::revolve(1, ObjectKind::Bottle, Material::WhiteGlossy, 0.04,
                                   {{0, -0.05}, {0.04, -0.05}, {0.01, 0.05}, {0, 0.05}});
  b.T_B_O = Pose::Identity();
  double t;
  Eigen::Vector3d n;
  REQUIRE(intersectObject(b, {-1, 0, 0}, {1, 0, 0}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.025).margin(1e-12));
  // The cone normal tilts upwards by atan(0.03 / 0.1).
  CHECK(n.z() == Approx(std::sin(std::atan(0.3))).margin(1e-9));
  // The floor plane of the world: a downward ray from 0.5 m hits at t = 0.5.
  BinGeometry bin;
  World w(bin, 0.5, 0.4);
  Hit hit;
  const Eigen::Vector3d above = w.T_B_bin() * Eigen::Vector3d(0.05, 0.02, 0.5);
  REQUIRE(w.raycast(above, {0, 0, -1}, 0, 10, hit));
  CHECK(hit.object == -1);
  CHECK(hit.t == Approx(0.5).margin(1e-12));
  // A ray towards a wall hits the inner face at the half width.
  const Eigen::Vector3d mid = w.T_B_bin() * Eigen::Vector3d(0, 0, 0.1);
  REQUIRE(w.raycast(mid, {1, 0, 0}, 0, 10, hit));
  CHECK(hit.object == -2);
  CHECK(hit.t == Approx(bin.inner_size_m[0] / 2).margin(1e-12));
}

TEST_CASE("Surface distance is exact for cylinders") {
  const SimObject o = uprightCylinder(0.05, 0.2, {0, 0, 0});
  Eigen::Vector3d n;
  CHECK(o.surfaceDistance({0.08, 0, 0}, &n) == Approx(0.03));
  CHECK(n.x() == Approx(1.0));
  CHECK(o.surfaceDistance({0, 0, 0.15}, &n) == Approx(0.05));
  CHECK(n.z() == Approx(1.0));
  CHECK(o.surfaceDistance({0.08, 0, 0.14}) == Approx(std::hypot(0.03, 0.04)));
  CHECK(o.surfaceDistance({0.04, 0, 0}) == Approx(-0.01));
}

TEST_CASE("Real shapes: open tubes, cans with rims, lids and domes, chamfered pellets") {
  const SimObject tube = SimObject::cylinder(0, ObjectKind::Tube, Material::DarkMatte, 0.02, 0.1, {.wall_m = 0.002});
  const SimObject can = SimObject::cylinder(1, ObjectKind::Can, Material::Metal, 0.03, 0.1,
                                            {.rim_bead_m = 0.0006, .lid_recess_m = 0.003, .dome_m = 0.006});
  const SimObject pellet = SimObject::cylinder(2, ObjectKind::Pellet, Material::DarkMatte, 0.012, 0.05, {.chamfer_m = 0.001});
  double t;
  Eigen::Vector3d n;
  // Down the tube's axis: through the hole, no hit; into the wall's top ring: hit at z = 0.05.
  CHECK_FALSE(intersectObject(tube, {0, 0, 1}, {0, 0, -1}, 0, 10, t, n));
  REQUIRE(intersectObject(tube, {0.019, 0, 1}, {0, 0, -1}, 0, 10, t, n));
  CHECK(t == Approx(0.95).margin(1e-12));
  // Into the hole at a slant: the inner wall, its normal towards the axis.
  const Eigen::Vector3d o(0.0, 0, 0.06), d = Eigen::Vector3d(0.018, 0, -0.04).normalized();
  REQUIRE(intersectObject(tube, o, d, 0, 10, t, n));
  CHECK((o + t * d).x() == Approx(0.018).margin(1e-9));
  CHECK(n.x() == Approx(-1.0).margin(1e-9));
  CHECK(tube.surfaceDistance({0, 0, 0}) == Approx(0.018));  // the middle of the hole is outside
  CHECK(tube.contains({0.019, 0, 0}));
  CHECK_FALSE(tube.contains({0.01, 0, 0}));
  // The can: its lid 3 mm under the rim, the bead stands out 0.6 mm, the bottom is domed.
  REQUIRE(intersectObject(can, {0, 0, 1}, {0, 0, -1}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.047).margin(1e-12));
  CHECK(n.z() == Approx(1.0));
  REQUIRE(intersectObject(can, {-1, 0, 0.0485}, {1, 0, 0}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.0306).margin(1e-9));
  REQUIRE(intersectObject(can, {-1, 0, 0}, {1, 0, 0}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.03).margin(1e-12));
  // The dome: 6 mm above the bottom rim at the axis, falling to the rim (inset 1.8 mm).
  REQUIRE(intersectObject(can, {0.0141, 0, -1}, {0, 0, 1}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.047).margin(1e-9));
  CHECK(n.z() < -0.9);
  CHECK(can.boundingRadius() == Approx(std::hypot(0.03, 0.05)));  // the rim's top corner
  // The pellet's chamfer: a 45-degree ring between r - c and r.
  REQUIRE(intersectObject(pellet, {0.0115, 0, 1}, {0, 0, -1}, 0, 10, t, n));
  CHECK(t == Approx(1 - 0.0245).margin(1e-12));
  CHECK(n.z() == Approx(std::sqrt(0.5)).margin(1e-9));
  CHECK(n.x() == Approx(std::sqrt(0.5)).margin(1e-9));
  // Every shape: seeded random rays agree with a march on contains(), the hit lies on the
  // surface and both normals agree.
  Rng rng(11);
  for (const SimObject* base : {&tube, &can, &pellet}) {
    SimObject obj = *base;
    obj.T_B_O.linear() = rotationFromAbc(0.4, -0.9, 0.3);
    obj.T_B_O.translation() = Eigen::Vector3d(0.01, -0.02, 0.03);
    int hits = 0;
    for (int k = 0; k < 300; ++k) {
      const Eigen::Vector3d from = obj.T_B_O.translation() + 0.3 * Eigen::Vector3d(rng.normal(0, 1), rng.normal(0, 1), rng.normal(0, 1)).normalized();
      const Eigen::Vector3d target = obj.T_B_O.translation() + Eigen::Vector3d(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.05, 0.05));
      const Eigen::Vector3d dir = (target - from).normalized();
      const bool hit = intersectObject(obj, from, dir, 0, 10, t, n);
      double march = 0;
      while (march < 0.6 && !obj.contains(from + march * dir)) march += 2e-5;
      if (!hit) {
        CHECK(march >= 0.6);
        continue;
      }
      ++hits;
      CHECK(t == Approx(march).margin(4e-5));
      Eigen::Vector3d n_sd;
      CHECK(std::abs(obj.surfaceDistance(from + t * dir, &n_sd)) < 1e-9);
      CHECK(n.dot(dir) <= 1e-9);  // the outward normal faces the ray
      CHECK(n.dot(n_sd) > 0.7);   // (differs only on an edge)
    }
    CHECK(hits > 50);
  }
}

TEST_CASE("Scanner: a flat floor gives the analytic range / and occlusion hides points") {
  ScannerConfig sc;
  sc.points_per_profile = 101;
  SimConfig simc;
  simc.range_noise_m = 0;
  simc.outlier_fraction = 0;
  simc.dark_matte.dropout = 0;
  simc.dark_matte.grazing_dropout = 0;
  BinGeometry bin;
  bin.inner_size_m = {2.0, 2.0};  // walls far away
  World w(bin, 0.5, 0.4);
  SimScannerModel model(sc, simc);
  // Scanner 0.6 m above the floor looking down (L z = -B z).
  Pose T_B_L = w.T_B_bin() * poseFromXyzAbc({0, 0, 0.6}, {0, 0, 180});
  Rng rng(1);
  Profile p;
  model.render(w, T_B_L, rng, p);
  int valid = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!p.valid[i]) continue;
    ++valid;
    CHECK(p.z_m[i] == Approx(0.6).margin(1e-6));  // range along L z is the height everywhere
  }
  CHECK(valid == 101);
  // A cylinder under the middle beams: they now measure its top, 0.6 - 0.1 = 0.5 m.
  w.objects().push_back(uprightCylinder(0.03, 0.1, w.T_B_bin() * Eigen::Vector3d(0, 0, 0.05)));
  std::vector<int> ids;
  model.render(w, T_B_L, rng, p, &ids);
  const std::size_t mid = 50;
  REQUIRE(p.valid[mid]);
  CHECK(p.z_m[mid] == Approx(0.5).margin(1e-6));
  CHECK(ids[mid] == 0);
  // Receiver occlusion: a tall cylinder beside the laser plane, between the floor spot and
  // the receiver (at +baseline along L y, i.e. -y in the bin frame), blocks the return.
  World w2(bin, 0.5, 0.4);
  w2.objects().push_back(uprightCylinder(0.02, 0.4, w2.T_B_bin() * Eigen::Vector3d(0.0, -0.03, 0.2)));
  model.render(w2, T_B_L, rng, p, &ids);
  CHECK_FALSE(p.valid[mid]);  // the laser reaches the floor near x = 0 but the receiver cannot see it
  // With a zero baseline the same spot is visible again (laser-ray occlusion only).
  ScannerConfig sc0 = sc;
  sc0.baseline_m = 0;
  SimScannerModel model0(sc0, simc);
  model0.render(w2, T_B_L, rng, p, &ids);
  CHECK(p.valid[mid]);
  CHECK(p.z_m[mid] == Approx(0.6).margin(1e-6));
}

TEST_CASE("Scene generation is seeded / inside the bin and free of interpenetration") {
  SimConfig cfg;
  cfg.objects = 25;
  cfg.mix = "mixed";
  BinGeometry bin;
  World a(bin, 0.5, 0.4), b(bin, 0.5, 0.4), c(bin, 0.5, 0.4);
  const int na = SceneGenerator(cfg).generate(a, 42);
  SceneGenerator(cfg).generate(b, 42);
  SceneGenerator(cfg).generate(c, 43);
  CHECK(na == 25);
  CHECK(a.truthJson() == b.truthJson());
  CHECK(a.truthJson() != c.truthJson());
  for (int i = 0; i < na; ++i) {
    // No object may overlap another by more than the contact tolerance (0.3 mm), nor leave the bin.
    CHECK_FALSE(a.collides(a.objects()[i], i, 0.0005));
  }
  // Something rests on something else: a pile, not a single layer.
  int stacked = 0;
  for (const auto& o : a.objects()) {
    const Eigen::Vector3d cz = a.T_B_bin().inverse() * o.T_B_O.translation();
    if (cz.z() > o.boundingRadius() + 0.01) ++stacked;
  }
  CHECK(stacked >= 1);
}

TEST_CASE("Grasp tolerance: position / angle and rod collisions") {
  SimConfig cfg;
  cfg.grasp_position_tol_m = 0.005;
  cfg.grasp_angle_tol_deg = 10;
  BinGeometry bin;
  World w(bin, 0.5, 0.4);
  // A lying pellet along bin x at the centre.
  SimObject o = SimObject::cylinder(0, ObjectKind::Pellet, Material::DarkMatte, 0.012, 0.05);
  o.T_B_O = w.T_B_bin() * poseFromXyzAbc({0, 0, 0.012}, {0, 90, 0});
  w.objects().push_back(o);
  GripperGeometry g;
  auto toolAt = [&](const Eigen::Vector3d& p_bin, double tilt_deg) {
    // Tool z points down into the object (the approach), tilted about bin x.
    return w.T_B_bin() * poseFromXyzAbc(p_bin, {0, 0, 180 + tilt_deg});
  };
  CHECK(evaluateGrasp(w, toolAt({0, 0, 0.024}, 0), g, cfg).result == GraspResult::Ok);
  CHECK(evaluateGrasp(w, toolAt({0.01, 0, 0.024}, 0), g, cfg).result == GraspResult::Ok);
  CHECK(evaluateGrasp(w, toolAt({0, 0, 0.031}, 0), g, cfg).result == GraspResult::PositionOff);
  CHECK(evaluateGrasp(w, toolAt({0, 0, 0.024}, 25), g, cfg).result == GraspResult::AngleOff);
  // On the curved flank: the normal there tilts 30 degrees, so a vertical approach fails and
  // one tilted with the normal succeeds.
  const double s = std::sin(deg2rad(30)), c = std::cos(deg2rad(30));
  const Eigen::Vector3d flank(0, 0.012 * s, 0.012 + 0.012 * c);
  CHECK(evaluateGrasp(w, toolAt(flank, 0), g, cfg).result == GraspResult::AngleOff);
  CHECK(evaluateGrasp(w, toolAt(flank, -30), g, cfg).result == GraspResult::Ok);
  // Beside a wall, tilted into it: the rod hits the wall.
  World w2(bin, 0.5, 0.4);
  SimObject near = o;
  near.T_B_O = w2.T_B_bin() * poseFromXyzAbc({0, 0.19 - 0.012, 0.012}, {0, 90, 0});
  w2.objects().push_back(near);
  const auto wall_pick = toolAt({0, 0.178, 0.024}, -20);  // the rod leans towards +y
  CHECK(rodHitsWall(w2, wall_pick, g));
  CHECK(evaluateGrasp(w2, wall_pick, g, cfg).result == GraspResult::RodHitsWall);
}

TEST_CASE("A held part is watched on the whole way: under the rim it hits the wall, over the rim it is clear") {
  BinGeometry bin;
  World w(bin, 0.5, 0.4);
  SimObject bottle = SimObject::cylinder(0, ObjectKind::Bottle, Material::DarkMatte, 0.03, 0.20);
  bottle.T_B_O = w.T_B_bin() * poseFromXyzAbc({0, 0, 0.10}, {0, 0, 0});  // standing, top at 0.20
  w.objects().push_back(bottle);
  const GripperGeometry g;
  auto cupAt = [&](double y, double z) { return w.T_B_bin() * poseFromXyzAbc({0, y, z}, {0, 0, 180}); };
  const HeldPart held = holdPart(w, 0, cupAt(0, 0.20));
  CHECK(held.radius > 0.1);
  // Lifted straight up in the middle: clear all the way.
  for (double z = 0.20; z < 0.60; z += 0.02) CHECK_FALSE(transitHitsWall(w, cupAt(0, z), g, &held));
  // Carried across the wall (inner face at y 0.2) with the cup 5 cm over the rim: the bottle
  // hanging 20 cm below it is in the wall; the rod alone is clear.
  CHECK(transitHitsWall(w, cupAt(0.205, 0.30), g, &held));
  CHECK_FALSE(transitHitsWall(w, cupAt(0.205, 0.30), g, nullptr));
  // With the part's lowest point over the rim, clear.
  CHECK_FALSE(transitHitsWall(w, cupAt(0.205, 0.47), g, &held));
  // Without a part the rod below the rim is in the wall.
  CHECK(transitHitsWall(w, cupAt(0.205, 0.20), g, nullptr));
}

TEST_CASE("Lifting removes the object and settles what rested on it") {
  SimConfig cfg;
  cfg.nudge_probability = 1.0;
  BinGeometry bin;
  World w(bin, 0.5, 0.4);
  SimObject bottom = SimObject::cylinder(0, ObjectKind::Pellet, Material::DarkMatte, 0.012, 0.05);
  bottom.T_B_O = w.T_B_bin() * poseFromXyzAbc({0, 0, 0.012}, {0, 90, 0});
  SimObject top = bottom;
  top.id = 1;
  top.T_B_O = w.T_B_bin() * poseFromXyzAbc({0, 0, 0.1}, {90, 90, 0});
  w.objects() = {bottom, top};
  REQUIRE(SceneGenerator::drop(w, 1));
  const double z_before = (w.T_B_bin().inverse() * w.objects()[1].T_B_O.translation()).z();
  CHECK(z_before == Approx(0.036).margin(0.001));  // resting on the bottom pellet
  Rng rng(3);
  const auto moved = liftObject(w, 0, cfg, rng);
  CHECK_FALSE(w.objects()[0].present);
  REQUIRE(moved.size() == 1);
  CHECK(moved[0] == 1);
  const double z_after = (w.T_B_bin().inverse() * w.objects()[1].T_B_O.translation()).z();
  CHECK(z_after == Approx(0.012).margin(0.001));  // fell onto the floor
}

namespace {
// A scanner 0.6 m above the floor of a bin, looking down, with nothing random but `realism`.
struct RealismRig {
  ScannerConfig sc;
  SimConfig simc;
  BinGeometry bin;
  RealismRig() {
    sc.points_per_profile = 401;
    sc.fan_angle_deg = 60;
    simc.outlier_fraction = 0;
    for (MaterialConfig* m : {&simc.dark_matte, &simc.metal, &simc.white_glossy}) {
      m->dropout = 0;
      m->grazing_dropout = 0;
      m->spurious = 0;
    }
  }
  Pose T_B_L(const World& w) const { return w.T_B_bin() * poseFromXyzAbc({0, 0, 0.6}, {0, 0, 180}); }
};
}  // namespace

TEST_CASE("Scanner realism: fan edge, noise growing with range, dark dropout") {
  RealismRig rig;
  rig.simc.range_noise_m = 0;
  rig.simc.realism.fan_edge_deg = 5;
  World w(rig.bin, 0.5, 0.4);
  SimScannerModel model(rig.sc, rig.simc);
  Rng rng(5);
  Profile p;
  model.render(w, rig.T_B_L(w), rng, p);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double th = rad2deg(std::asin(model.beam(static_cast<int>(i)).x()));
    if (std::abs(th) > 25 + 1e-6) CHECK_FALSE(p.valid[i]);
    if (std::abs(th) < 20) CHECK(p.valid[i]);
  }
  // Noise: measured on the floor at 0.6 m and on a table at 0.3 m; with exponent 2 the
  // standard deviations differ by (0.6 / 0.3)^2 = 4.
  auto floor_sigma = [&](double height, double exponent) {
    RealismRig r2;
    r2.simc.range_noise_m = 0.0002;
    r2.simc.realism.noise_exponent = exponent;
    World wf(r2.bin, 0.5, 0.4);
    SimScannerModel m(r2.sc, r2.simc);
    Rng rr(7);
    std::vector<double> z;
    for (int k = 0; k < 20; ++k) {
      m.render(wf, wf.T_B_bin() * poseFromXyzAbc({0, 0, height}, {0, 0, 180}), rr, p);
      for (std::size_t i = 150; i < 250; ++i)
        if (p.valid[i]) z.push_back(p.z_m[i] - height);
    }
    double ss = 0;
    for (double v : z) ss += v * v;
    return std::sqrt(ss / static_cast<double>(z.size()));
  };
  const double mid = 0.5 * (rig.sc.z_min_m + rig.sc.z_max_m);
  CHECK(floor_sigma(0.6, 0) == Approx(0.0002).epsilon(0.1));
  CHECK(floor_sigma(0.6, 2) == Approx(0.0002 * (0.6 / mid) * (0.6 / mid)).epsilon(0.1));
  CHECK(floor_sigma(0.6, 2) / floor_sigma(0.3, 2) == Approx(4.0).epsilon(0.15));
  // Dark dropout: a dark cylinder under the scanner returns nothing at dark_dropout 1.
  w.objects().push_back(uprightCylinder(0.04, 0.1, w.T_B_bin() * Eigen::Vector3d(0, 0, 0.05)));
  std::vector<int> ids;
  rig.simc.realism.dark_dropout = 1.0;
  SimScannerModel dark(rig.sc, rig.simc);
  dark.render(w, rig.T_B_L(w), rng, p, &ids);
  for (std::size_t i = 0; i < p.size(); ++i) CHECK(ids[i] != 0);
  CHECK(std::count(ids.begin(), ids.end(), -1) > 200);  // the floor still returns
}

TEST_CASE("Scanner realism: mixed pixels lie between the surfaces of a depth edge") {
  RealismRig rig;
  rig.simc.range_noise_m = 0.00005;
  World w(rig.bin, 0.5, 0.4);
  // A box-like step: a wide cylinder 0.1 m high; its top edge is a 100 mm depth edge.
  w.objects().push_back(uprightCylinder(0.06, 0.1, w.T_B_bin() * Eigen::Vector3d(0, 0, 0.05)));
  auto between = [&](double mixed) {
    rig.simc.realism.mixed_pixels = mixed;
    SimScannerModel m(rig.sc, rig.simc);
    Rng rng(3);
    Profile p;
    int n = 0;
    for (int k = 0; k < 50; ++k) {
      m.render(w, rig.T_B_L(w), rng, p);
      for (std::size_t i = 0; i < p.size(); ++i)
        if (p.valid[i] && std::abs(p.x_m[i]) < 0.2 && p.z_m[i] > 0.501 && p.z_m[i] < 0.599) ++n;  // neither top nor floor
    }
    return n;
  };
  CHECK(between(0.0) == 0);
  CHECK(between(1.0) >= 50);  // two edges per profile, one mixed point each
}

TEST_CASE("Scanner realism: glints on metal, ghosts from the walls") {
  RealismRig rig;
  rig.simc.range_noise_m = 0.00005;
  World w(rig.bin, 0.5, 0.4);
  SimObject can = uprightCylinder(0.05, 0.1, w.T_B_bin() * Eigen::Vector3d(0, 0, 0.05));
  can.material = Material::Metal;
  w.objects().push_back(can);
  auto on_top = [&](double glint, int* bad) {
    rig.simc.realism.glint = glint;
    rig.simc.realism.glint_deg = 20;  // the receiver is 9.5 deg off the mirror direction of the top
    SimScannerModel m(rig.sc, rig.simc);
    Rng rng(9);
    Profile p;
    std::vector<int> ids;
    int valid = 0;
    *bad = 0;
    for (int k = 0; k < 20; ++k) {
      m.render(w, rig.T_B_L(w), rng, p, &ids);
      for (std::size_t i = 0; i < p.size(); ++i) {
        const double x = std::tan(std::asin(m.beam(static_cast<int>(i)).x())) * 0.5;
        if (std::abs(x) > 0.04) continue;  // beams onto the top face
        valid += p.valid[i];
        if (p.valid[i] && std::abs(p.z_m[i] - 0.5) > 0.0005) ++*bad;
      }
    }
    return valid;
  };
  int bad0 = 0, bad1 = 0;
  const int v0 = on_top(0.0, &bad0);
  const int v1 = on_top(1.0, &bad1);
  CHECK(bad0 == 0);
  CHECK(v1 < 0.7 * v0);  // half of the saturated spots give no peak
  CHECK(bad1 > 0.2 * v1);  // the others a shifted one
  // Ghosts: near a long wall the receiver sees the line's mirror image in it and triangulates
  // points in the laser plane that lie on no surface (above the floor, inside the bin).
  World empty(rig.bin, 0.5, 0.4);
  rig.simc.realism.wall_ghost = 1.0;
  SimScannerModel m(rig.sc, rig.simc);
  Rng rng(2);
  Profile p;
  std::vector<int> ids;
  int ghosts = 0, off_surface = 0;
  for (double y : {-0.17, 0.17}) {
    const Pose T_B_L = empty.T_B_bin() * poseFromXyzAbc({0, y, 0.6}, {0, 0, 180});
    m.render(empty, T_B_L, rng, p, &ids);
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (ids[i] != -4) continue;
      ++ghosts;
      const Eigen::Vector3d g = empty.T_B_bin().inverse() * (T_B_L * Eigen::Vector3d(p.x_m[i], 0, p.z_m[i]));
      CHECK(g.y() == Approx(y).margin(1e-6));  // in the laser plane
      if (g.z() > 0.01 && std::abs(g.x()) < 0.29) ++off_surface;
    }
  }
  CHECK(ghosts > 20);
  CHECK(off_surface > ghosts / 2);  // (a spot right at the wall has its ghost close by)
  rig.simc.realism.wall_ghost = 0.0;
  SimScannerModel no_ghosts(rig.sc, rig.simc);
  no_ghosts.render(empty, empty.T_B_bin() * poseFromXyzAbc({0, 0.17, 0.6}, {0, 0, 180}), rng, p, &ids);
  CHECK(std::count(ids.begin(), ids.end(), -4) == 0);
}

TEST_CASE("Realistic bins: each has its share of standing objects, and real shapes") {
  SimConfig cfg;
  cfg.objects = 20;
  cfg.mix = "mixed";
  cfg.standing_fraction = 0.3;
  cfg.realism = SimRealism::harsh();
  BinGeometry bin;
  int open_tubes = 0, rimmed_cans = 0, chamfered = 0, metal = 0;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    INFO("seed " << seed);
    World w(bin, 0.5, 0.4);
    const int placed = SceneGenerator(cfg).generate(w, seed);
    int standing = 0;
    for (int i = 0; i < placed; ++i) {
      const auto& o = w.objects()[i];
      standing += std::abs(o.axis().z()) > 0.9 ? 1 : 0;
      open_tubes += (o.kind == ObjectKind::Tube && o.outline.front().x() > 0) ? 1 : 0;  // off the axis: a hole
      rimmed_cans += (o.kind == ObjectKind::Can && o.outline.size() > 4) ? 1 : 0;  // rims, lid, dome
      chamfered += (o.outline.size() == 6 && o.kind != ObjectKind::Bottle) ? 1 : 0;
      metal += o.material == Material::Metal ? 1 : 0;
      CHECK_FALSE(w.collides(o, i, 0.0005));
    }
    CHECK(standing >= 0.2 * placed);
  }
  // Every kind of real shape turns up in five bins.
  CHECK(open_tubes > 0);
  CHECK(chamfered > 0);
  CHECK(metal > 0);
  CHECK(rimmed_cans > 0);
}
