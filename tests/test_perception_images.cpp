#include <catch2/catch.hpp>

#include "drivers/sim/sim_cell.h"
#include "perception/disturbance.h"
#include "perception/pipeline.h"
#include "perception/preprocess.h"
#include "perception/scan_assembler.h"
#include "perception/top_face.h"

using namespace cell;
using namespace cell::perception;

namespace {
struct Scene {
  BinGeometry bin;
  FramesConfig frames;
  CameraConfig camera;
  ScannerConfig scanner;
  SimConfig sim;
  Scene() {
    camera.intrinsics.k = {816, 683, 800, 800, 407.5, 341, 0, 0, 0, 0, 0};  // a third of the real sensor
    scanner.points_per_profile = 640;
    sim.objects = 0;
  }
  Pose T_B_C() const { return camera.view_pose.pose() * frames.T_E_C.pose(); }
};

OrganizedCloud sweep(const sim::SimCell& cell, const Scene& s, Rng& rng) {
  std::vector<Profile> profiles(700);
  std::vector<perception::ProfileView> views;
  std::vector<StampedPose> poses;
  const Pose a = s.bin.T_B_bin.pose() * poseFromXyzAbc({0, -0.22, 0.75}, {0, 0, 180});
  const Pose b = s.bin.T_B_bin.pose() * poseFromXyzAbc({0, 0.22, 0.75}, {0, 0, 180});
  for (int k = 0; k < 700; ++k) {
    const Pose T_B_E = interpolate(a, b, k / 699.0);
    poses.push_back({k * 1000, T_B_E});
    cell.scanner().render(const_cast<sim::SimCell&>(cell).world(), T_B_E * s.frames.T_E_L.pose(), rng, profiles[k]);
    views.push_back({k * 1000, profiles[k].x_m.data(), profiles[k].z_m.data(), nullptr, 640});
  }
  OrganizedCloud oc;
  ScanAssembler(s.frames.T_E_L.pose()).assemble(views, poses, oc);
  return oc;
}
}  // namespace

TEST_CASE("Top-face path finds standing pellets in the rendered image") {
  Scene s;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  std::vector<Eigen::Vector3d> tops;
  int id = 0;
  for (const Eigen::Vector2d& xy : {Eigen::Vector2d(-0.1, 0.05), Eigen::Vector2d(0.12, -0.08), Eigen::Vector2d(0.0, 0.0)}) {
    auto o = sim::SimObject::cylinder(id++, sim::ObjectKind::StandingPellet, sim::Material::DarkMatte, 0.012, 0.05);
    o.T_B_O = T_B_bin * poseFromXyzAbc({xy.x(), xy.y(), 0.025}, {0, 0, 0});
    cell.world().objects().push_back(o);
    tops.push_back(T_B_bin * Eigen::Vector3d(xy.x(), xy.y(), 0.05));
  }
  Rng rng(3);
  const OrganizedCloud oc = sweep(cell, s, rng);
  Image img;
  cell.camera().render(cell.world(), s.T_B_C(), rng, img);
  const CameraModel cam(s.camera.intrinsics.k);
  PerceptionConfig cfg;
  cfg.region_profile = "pellets";
  PerceptionInput in;
  in.cloud = &oc;
  in.bin = &s.bin;
  in.viewpoint = (T_B_bin * Eigen::Vector3d(0, 0, 1)).cast<float>();
  in.image = {img.width, img.height, img.data.data()};
  in.camera = &cam;
  in.T_B_C = s.T_B_C();
  const auto out = perceive(in, cfg);
  CAPTURE(out.scale.voxel_m, out.scale.spacing_m, out.scale.noise_m, out.scale.normal_radius_m, out.scale.region_min_size);
  int found = 0;
  for (const auto& top : tops) {
    for (const auto& d : out.detections) {
      if (d.kind == perception::DetectionKind::TopFace && (d.centroid - top).norm() < 0.002) {
        ++found;
        CHECK(d.approach_normal.dot(Eigen::Vector3d::UnitZ()) > 0.99);
        CHECK(d.radius_m == Approx(0.012).margin(0.0025));
        CHECK(d.graspable);
      }
    }
  }
  CHECK(found == 3);
}

TEST_CASE("Disturbance mask covers the changed area and removes the points seen there") {
  Scene s;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  for (int i = 0; i < 2; ++i) {
    auto o = sim::SimObject::cylinder(i, sim::ObjectKind::Pellet, sim::Material::DarkMatte, 0.012, 0.05);
    o.T_B_O = T_B_bin * poseFromXyzAbc({i == 0 ? -0.1 : 0.1, 0.0, 0.012}, {0, 90, 0});
    cell.world().objects().push_back(o);
  }
  Rng rng(4);
  const OrganizedCloud oc = sweep(cell, s, rng);
  Image before, after;
  cell.camera().render(cell.world(), s.T_B_C(), rng, before);
  // Nudge the second pellet by 15 mm.
  cell.world().objects()[1].T_B_O.translation() += T_B_bin.linear() * Eigen::Vector3d(0.0, 0.015, 0.0);
  cell.camera().render(cell.world(), s.T_B_C(), rng, after);
  PerceptionConfig cfg;
  const Mask m = changedPixels({before.width, before.height, before.data.data()}, {after.width, after.height, after.data.data()},
                               cfg.disturbance);
  REQUIRE(m.width == before.width);
  CHECK(m.count() > 200);
  const CameraModel cam(s.camera.intrinsics.k);
  // The first pellet's pixels did not change; the second's did.
  const auto uv0 = cam.project(s.T_B_C().inverse() * (T_B_bin * Eigen::Vector3d(-0.1, 0, 0.024)));
  REQUIRE(uv0);
  CHECK_FALSE(m.at(static_cast<int>(uv0->x()), static_cast<int>(uv0->y())));
  // Points and patches: crop, segment, then apply the mask.
  PerceptionInput in;
  in.cloud = &oc;
  in.bin = &s.bin;
  in.viewpoint = (T_B_bin * Eigen::Vector3d(0, 0, 1)).cast<float>();
  const auto out = perceive(in, cfg);
  REQUIRE(out.detections.size() >= 2);
  const auto r = applyDisturbance(out.cloud, out.patches, m, cam, s.T_B_C(), cfg.disturbance);
  CHECK(!r.removed_points.empty());
  // Exactly the patches of the nudged pellet (x > 0.65) are touched.
  for (int p : r.touched_patches) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int i : out.patches[p]) mean += out.cloud.xyz[i].cast<double>();
    mean /= static_cast<double>(out.patches[p].size());
    CHECK(mean.x() > 0.65);
  }
  CHECK_FALSE(r.touched_patches.empty());
  // Mismatched images give an empty mask rather than a crash.
  CHECK(changedPixels({10, 10, before.data.data()}, {12, 10, after.data.data()}, cfg.disturbance).data.empty());
}

namespace {
PerceptionInput binInput(const Scene& s, const OrganizedCloud& oc) {
  PerceptionInput in;
  in.cloud = &oc;
  in.bin = &s.bin;
  in.viewpoint = (s.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
  return in;
}
const Detection* nearestOfKind(const PerceptionOutput& out, DetectionKind kind, const Eigen::Vector3d& p, double within) {
  const Detection* best = nullptr;
  for (const auto& d : out.detections)
    if (d.kind == kind && (d.centroid - p).norm() < within) {
      within = (d.centroid - p).norm();
      best = &d;
    }
  return best;
}
}  // namespace

TEST_CASE("Real tops from the laser alone: a chamfered pellet, a can's rim around its recessed lid, an open tube's ring") {
  Scene s;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  auto pellet = sim::SimObject::cylinder(0, sim::ObjectKind::StandingPellet, sim::Material::DarkMatte, 0.012, 0.05, {.chamfer_m = 0.0006});
  pellet.T_B_O = T_B_bin * poseFromXyzAbc({-0.12, 0.05, 0.025}, {0, 0, 0});
  auto can = sim::SimObject::cylinder(1, sim::ObjectKind::Can, sim::Material::DarkMatte, 0.033, 0.1,
                                      {.rim_bead_m = 0.0006, .lid_recess_m = 0.003, .dome_m = 0.006});
  can.T_B_O = T_B_bin * poseFromXyzAbc({0.05, -0.05, 0.05}, {0, 0, 0});
  auto tube = sim::SimObject::cylinder(2, sim::ObjectKind::Tube, sim::Material::DarkMatte, 0.022, 0.12, {.wall_m = 0.002});
  tube.T_B_O = T_B_bin * poseFromXyzAbc({0.15, 0.08, 0.06}, {0, 0, 0});
  cell.world().objects() = {pellet, can, tube};
  PerceptionConfig cfg;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    CAPTURE(seed);
    Rng rng(seed);
    const OrganizedCloud oc = sweep(cell, s, rng);
    const auto out = perceive(binInput(s, oc), cfg);
    const Detection* p = nearestOfKind(out, DetectionKind::TopFace, T_B_bin * Eigen::Vector3d(-0.12, 0.05, 0.05), 0.003);
    REQUIRE(p != nullptr);
    CHECK(p->radius_from_rim);
    CHECK(p->radius_m == Approx(0.012).margin(0.0004));  // the top's outline: the chamfer is part of it
    CHECK((p->centroid - T_B_bin * Eigen::Vector3d(-0.12, 0.05, 0.05)).head<2>().norm() < 0.0005);
    CHECK(p->graspable);
    // The lid lies 3 mm under the rim: the top's circle is the rim's (bead included), whether
    // the lid and the rim came as one face or the lid alone, recessed inside the rim.
    const Detection* c = nearestOfKind(out, DetectionKind::TopFace, T_B_bin * Eigen::Vector3d(0.05, -0.05, 0.0985), 0.003);
    REQUIRE(c != nullptr);
    if (c->recessed) CHECK(c->rim_height_m == Approx(0.003).margin(0.0015));
    CHECK(c->radius_m == Approx(0.0336).margin(0.0006));
    CHECK((c->centroid - T_B_bin * Eigen::Vector3d(0.05, -0.05, 0.0985)).head<2>().norm() < 0.0008);
    // The open tube's end is a ring: nothing for the cup at its middle.
    for (const auto& d : out.detections) {
      const Eigen::Vector3d q = T_B_bin.inverse() * d.centroid;
      if (d.kind == DetectionKind::TopFace && std::hypot(q.x() - 0.15, q.y() - 0.08) < 0.022) {
        CHECK_FALSE(d.graspable);
        REQUIRE(d.refusal != nullptr);
        CHECK(std::string(d.refusal).find("ring") != std::string::npos);
      }
    }
  }
}

TEST_CASE("The camera's circle is the rim in the image, not the edge of the search mask") {
  // A dark top on a bright floor: the circle found must not follow the mask's margin.
  Scene s;
  s.camera.intrinsics.k = {2448, 2048, 2400, 2400, 1223.5, 1023.5, 0, 0, 0, 0, 0};  // the real sensor: 0.3 mm a pixel here
  s.sim.floor_albedo = 0.9;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  auto o = sim::SimObject::cylinder(0, sim::ObjectKind::StandingPellet, sim::Material::DarkMatte, 0.015, 0.05);
  o.T_B_O = T_B_bin * poseFromXyzAbc({0.02, 0.01, 0.025}, {0, 0, 0});
  cell.world().objects() = {o};
  Rng rng(4);
  const OrganizedCloud oc = sweep(cell, s, rng);
  Image img;
  cell.camera().render(cell.world(), s.T_B_C(), rng, img);
  const CameraModel cam(s.camera.intrinsics.k);
  std::vector<double> radii;
  for (double margin : {6.0, 12.0, 24.0}) {
    PerceptionConfig cfg;
    cfg.top_face.mask_margin_px = margin;
    cfg.top_face.rim_raw_over_image = 1.01;  // the camera's answer, whatever the laser saw
    PerceptionInput in = binInput(s, oc);
    in.image = {img.width, img.height, img.data.data()};
    in.camera = &cam;
    in.T_B_C = s.T_B_C();
    const auto out = perceive(in, cfg);
    const Detection* d = nearestOfKind(out, DetectionKind::TopFace, T_B_bin * Eigen::Vector3d(0.02, 0.01, 0.05), 0.004);
    REQUIRE(d != nullptr);
    CAPTURE(margin);
    CAPTURE(d->radius_m, d->radius_from_rim, d->patch_size_m);
    CHECK(d->radius_from_image);
    CHECK(d->radius_m == Approx(0.015).margin(0.0004));
    radii.push_back(d->radius_m);
  }
  CHECK(*std::max_element(radii.begin(), radii.end()) - *std::min_element(radii.begin(), radii.end()) < 0.0004);
}

TEST_CASE("One detection per object: a tube split in two by another lying across it") {
  Scene s;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  auto lower = sim::SimObject::cylinder(0, sim::ObjectKind::Tube, sim::Material::DarkMatte, 0.02, 0.24);
  lower.T_B_O = T_B_bin * poseFromXyzAbc({-0.05, -0.08, 0.02}, {0, 90, 0});
  auto across = sim::SimObject::cylinder(1, sim::ObjectKind::Tube, sim::Material::DarkMatte, 0.018, 0.2);
  across.T_B_O = T_B_bin * poseFromXyzAbc({-0.05, -0.08, 0.058}, {90, 90, 0});
  cell.world().objects() = {lower, across};
  for (uint64_t seed = 1; seed <= 2; ++seed) {
    Rng rng(seed);
    const OrganizedCloud oc = sweep(cell, s, rng);
    for (bool merge : {false, true}) {
      CAPTURE(seed, merge);
      PerceptionConfig cfg;
      cfg.coaxial.merge = merge;
      const auto out = perceive(binInput(s, oc), cfg);
      int lower_dets = 0, across_dets = 0;
      for (const auto& d : out.detections) {
        if (d.kind != DetectionKind::Cylinder) continue;
        const Eigen::Vector3d a = T_B_bin.linear().transpose() * d.axis;
        if (std::abs(a.x()) > 0.99 && std::abs(d.radius_m - 0.02) < 0.0015) {
          ++lower_dets;
          CHECK(d.graspable);
          if (merge) {
            CHECK(d.pieces == 2);
            CHECK(d.length_m == Approx(0.24).margin(0.01));  // the object's length, over the gap
            CHECK(d.length_seen_m < d.length_m - 0.03);      // less the part under the other tube
          }
        }
        if (std::abs(a.y()) > 0.99 && std::abs(d.radius_m - 0.018) < 0.0015) ++across_dets;
      }
      CHECK(lower_dets == (merge ? 1 : 2));
      CHECK(across_dets == 1);
    }
  }
}

TEST_CASE("A can's recessed lid with part of its rim hidden by a taller neighbour: the circle is still the rim's") {
  Scene s;
  const Pose T_B_bin = s.bin.T_B_bin.pose();
  PerceptionConfig cfg;
  const double r = 0.03, bead = 0.0006;
  int found = 0;
  for (int side = 0; side < 4; ++side) {
    CAPTURE(side);
    sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
    auto can = sim::SimObject::cylinder(0, sim::ObjectKind::Can, sim::Material::DarkMatte, r, 0.1,
                                        {.rim_bead_m = bead, .lid_recess_m = 0.003, .dome_m = 0.006});
    can.T_B_O = T_B_bin * poseFromXyzAbc({0.0, 0.0, 0.05}, {0, 0, 0});
    // A bottle-high neighbour beside it: its shadows and its body hide part of the can's rim.
    const double a = side * kPi / 2 + 0.3, gap = r + 0.025 + 0.002;
    auto tall = sim::SimObject::cylinder(1, sim::ObjectKind::Tube, sim::Material::DarkMatte, 0.025, 0.22, {});
    tall.T_B_O = T_B_bin * poseFromXyzAbc({gap * std::cos(a), gap * std::sin(a), 0.11}, {0, 0, 0});
    cell.world().objects() = {can, tall};
    Rng rng(40 + side);
    const OrganizedCloud oc = sweep(cell, s, rng);
    const auto out = perceive(binInput(s, oc), cfg);
    const Eigen::Vector3d top = T_B_bin * Eigen::Vector3d(0.0, 0.0, 0.1);
    const Detection* c = nearestOfKind(out, DetectionKind::TopFace, top, 0.005);
    REQUIRE(c != nullptr);
    CHECK(c->radius_from_rim);
    CHECK(c->radius_m == Approx(r + bead).margin(0.0008));
    CHECK((c->centroid - top).head<2>().norm() < 0.0012);
    found += c->radius_from_rim ? 1 : 0;
  }
  CHECK(found == 4);
}

namespace {
// A top seen straight down by a camera 0.6 m above it (0.25 mm a pixel): a lid of radius ri
// (grey `lid`) inside a ring out to ro (grey `ring`) on a floor (grey `floor`), 4x4
// supersampled, with pixel noise; optionally a straight edge of another object beside it.
struct SyntheticTop {
  double ri = 0.02, ro = 0.022, lid = 30, ring = 110, floor = 170;
  double neighbour_gap_m = -1;  ///< > 0: a dark object's straight side this far beyond ro
};
// The camera drawTop draws for: 1000 x 1000 pixels, 0.6 m above the top, looking down.
const CameraIntrinsics kDrawnCamera{1000, 1000, 2400, 2400, 499.5, 499.5, 0, 0, 0, 0, 0};
Pose drawnCameraPose() {
  Pose T_B_C = Pose::Identity();
  T_B_C.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  T_B_C.translation() = Eigen::Vector3d(0, 0, 0.6);
  return T_B_C;
}
std::vector<uint8_t> drawTop(const SyntheticTop& t, const CameraIntrinsics& k, Rng& rng) {
  std::vector<uint8_t> img(static_cast<std::size_t>(k.width * k.height));
  const double mpp = 0.6 / k.fx;  // metres a pixel at the top's depth
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < 4; ++sy)
        for (int sx = 0; sx < 4; ++sx) {
          const double u = (x - k.cx + (sx + 0.5) / 4 - 0.5) * mpp, v = (y - k.cy + (sy + 0.5) / 4 - 0.5) * mpp;
          const double rho = std::hypot(u, v);
          double g = t.floor;
          if (t.neighbour_gap_m > 0 && u > t.ro + t.neighbour_gap_m) g = 20;
          if (rho < t.ro) g = t.ring;
          if (rho < t.ri) g = t.lid;
          sum += g;
        }
      img[static_cast<std::size_t>(y * k.width + x)] = static_cast<uint8_t>(std::clamp(sum / 16 + rng.normal(0, 2), 0.0, 255.0));
    }
  return img;
}
}  // namespace

TEST_CASE("The camera's circle of a top inside a ring (a lid in its rim, a face in its chamfer) is the outer edge, an object's side beside it is not (seeded)") {
  const CameraIntrinsics k = kDrawnCamera;
  const CameraModel cam(k);
  const Pose T_B_C = drawnCameraPose();
  Rng rng(2112);
  int inner_without = 0, cases = 0;
  for (int trial = 0; trial < 12; ++trial) {
    SyntheticTop t;
    t.ri = rng.uniform(0.012, 0.035);
    t.ro = t.ri + rng.uniform(0.0015, 0.003);  // a can's rolled rim, a pellet's chamfer
    t.lid = rng.uniform(10, 40);
    t.ring = t.lid + rng.uniform(70, 100);     // the lid's edge is the stronger one
    t.floor = t.ring + rng.uniform(40, 70);
    if (trial % 2 == 1) t.neighbour_gap_m = rng.uniform(0.001, 0.003);
    const std::vector<uint8_t> img = drawTop(t, k, rng);
    // The laser patch: the lid, cut on one side (a shadow).
    Cloud patch;
    for (double x = -t.ri; x <= t.ri; x += 0.0008)
      for (double y = -t.ri; y <= t.ri; y += 0.0008)
        if (std::hypot(x, y) < t.ri - 0.001 && x < 0.6 * t.ri) patch.xyz.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.0f);
    const PatchPca pca = patchPca(patch);
    CAPTURE(trial, t.ri, t.ro, t.neighbour_gap_m);
    TopFaceConfig cfg;
    const auto tf = detectTopFace(patch, pca, {k.width, k.height, img.data()}, cam, T_B_C, cfg);
    REQUIRE(tf);
    CAPTURE(tf->radius_m);
    // The top's outline is the outer edge, the neighbour's side and the shadow left out.
    CHECK(tf->radius_m == Approx(t.ro).margin(0.0006));
    CHECK(tf->centroid.head<2>().norm() < 0.0006);
    // Without the widening the search takes the stronger, inner edge.
    cfg.outer_edge_ratio = 1;
    const auto inner = detectTopFace(patch, pca, {k.width, k.height, img.data()}, cam, T_B_C, cfg);
    ++cases;
    inner_without += inner && std::abs(inner->radius_m - t.ri) < 0.0006 ? 1 : 0;
  }
  CHECK(inner_without >= cases / 2);
  // A plain disc keeps its circle with an object's side just beyond it.
  for (int trial = 0; trial < 6; ++trial) {
    SyntheticTop t;
    t.ri = t.ro = rng.uniform(0.012, 0.035);
    t.lid = t.ring = rng.uniform(10, 40);
    t.floor = t.lid + rng.uniform(80, 150);
    t.neighbour_gap_m = rng.uniform(0.0008, 0.003);
    const std::vector<uint8_t> img = drawTop(t, k, rng);
    Cloud patch;
    for (double x = -t.ri; x <= t.ri; x += 0.0008)
      for (double y = -t.ri; y <= t.ri; y += 0.0008)
        if (std::hypot(x, y) < t.ri - 0.001) patch.xyz.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.0f);
    const auto tf = detectTopFace(patch, patchPca(patch), {k.width, k.height, img.data()}, cam, T_B_C, TopFaceConfig{});
    CAPTURE(trial, t.ri, t.neighbour_gap_m);
    REQUIRE(tf);
    CHECK(tf->radius_m == Approx(t.ri).margin(0.0006));
  }
}

TEST_CASE("The camera's circle is refused where the laser saw something lower well inside it (a top standing on a wider one) (seeded)") {
  const CameraIntrinsics k = kDrawnCamera;
  const CameraModel cam(k);
  const Pose T_B_C = drawnCameraPose();
  Rng rng(2113);
  for (int trial = 0; trial < 6; ++trial) {
    // A dark top (ri) on a bright, wider one (ro) 30 mm lower, on a grey floor; the image's
    // outer edge is taken up to 1.5 x the circle (the ring is the wider object's face).
    SyntheticTop t;
    t.ri = rng.uniform(0.012, 0.02);
    t.ro = t.ri * rng.uniform(1.35, 1.45);
    t.lid = 20;
    t.ring = 150;
    t.floor = 80;
    const std::vector<uint8_t> img = drawTop(t, k, rng);
    for (const double ring_z : {-0.03, 0.0}) {  // lower: another object; level: one face out to ro
      std::vector<Eigen::Vector3f> pts;
      for (double x = -2 * t.ro; x <= 2 * t.ro; x += 0.0008)
        for (double y = -2 * t.ro; y <= 2 * t.ro; y += 0.0008) {
          const double rho = std::hypot(x, y);
          const double z = rho < t.ri ? 0.0 : rho < t.ro ? ring_z : -0.08;
          pts.emplace_back(Eigen::Vector3d(x, y, z + rng.normal(0, 0.0001)).cast<float>());
        }
      OrganizedCloud oc;
      oc.resize(1, static_cast<int>(pts.size()));
      oc.xyz = std::move(pts);
      PerceptionConfig cfg;
      cfg.top_face.outer_edge_ratio = 1.5;
      cfg.top_face.rim_raw = false;
      PerceptionInput in;
      in.cloud = &oc;
      in.viewpoint = Eigen::Vector3f(0, 0, 0.6f);
      in.image = {k.width, k.height, img.data()};
      in.camera = &cam;
      in.T_B_C = T_B_C;
      const auto out = perceive(in, cfg);
      const Detection* d = nullptr;
      for (const auto& x : out.detections)
        if (x.kind == DetectionKind::TopFace && std::abs(x.centroid.z()) < 0.002 && x.centroid.head<2>().norm() < 0.003) d = &x;
      CAPTURE(trial, t.ri, t.ro, ring_z);
      REQUIRE(d != nullptr);
      CAPTURE(d->radius_m, d->radius_from_rim, d->radius_from_image);
      if (ring_z < 0) {
        // The image alone gives the wider circle; the laser's rim stays.
        Cloud face;
        for (const auto& p : oc.xyz)
          if (std::abs(p.z()) < 0.001 && std::hypot(p.x(), p.y()) < t.ri - 0.001) face.xyz.push_back(p);
        const auto tf = detectTopFace(face, patchPca(face), {k.width, k.height, img.data()}, cam, T_B_C, cfg.top_face, t.ri);
        REQUIRE(tf);
        CHECK(tf->radius_m == Approx(t.ro).margin(0.001));
        CHECK_FALSE(d->radius_from_image);
        CHECK(d->radius_m == Approx(t.ri).margin(0.001));
      } else {
        CHECK(d->radius_from_image);
        CHECK(d->radius_m == Approx(t.ro).margin(0.001));
      }
    }
  }
}

TEST_CASE("The pipeline's answer does not depend on how its work is shared out: a mixed simulated bin with its image, perceived again and again, gives the same detections") {
  Scene s;
  s.sim.objects = 14;
  s.sim.mix = "mixed";
  s.sim.standing_fraction = 0.4;
  sim::SimCell cell(s.bin, s.frames, s.camera, s.scanner, s.sim);
  cell.generate(17);
  Rng rng(5);
  const OrganizedCloud oc = sweep(cell, s, rng);
  Image img;
  cell.camera().render(cell.world(), s.T_B_C(), rng, img);
  const CameraModel cam(s.camera.intrinsics.k);
  PerceptionInput in = binInput(s, oc);
  in.image = {img.width, img.height, img.data.data()};
  in.camera = &cam;
  in.T_B_C = s.T_B_C();
  PerceptionConfig cfg;
  cfg.region_profile = "general";
  const auto first = perceive(in, cfg);
  REQUIRE(first.patches.size() >= 8);  // enough to be shared out over the threads
  REQUIRE(first.detections.size() >= 4);
  for (int again = 0; again < 6; ++again) {
    const auto out = perceive(in, cfg);
    REQUIRE(out.detections.size() == first.detections.size());
    for (std::size_t i = 0; i < out.detections.size(); ++i) {
      CAPTURE(again, i);
      const Detection &a = first.detections[i], &b = out.detections[i];
      CHECK(a.kind == b.kind);
      CHECK(a.patch == b.patch);
      CHECK(a.centroid == b.centroid);
      CHECK(a.axis == b.axis);
      CHECK(a.radius_m == b.radius_m);
      CHECK(a.graspable == b.graspable);
      CHECK(a.radius_from_rim == b.radius_from_rim);
      CHECK(a.radius_from_image == b.radius_from_image);
    }
  }
}
