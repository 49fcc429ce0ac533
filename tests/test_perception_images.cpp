#include <catch2/catch.hpp>

#include "drivers/sim/sim_cell.h"
#include "perception/disturbance.h"
#include "perception/pipeline.h"
#include "perception/preprocess.h"
#include "perception/scan_assembler.h"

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
