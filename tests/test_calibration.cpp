// Commissioning: the laser's hand-eye calibration on the sphere (solver on synthetic data with
// known answers, degenerate pose sets refused, the sphere picked out of a sweep), the simulated
// cell's true frames and robot error, the config fragment through the strict loader, and
// cell-calibrate's procedure in the simulated cell.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <thread>

#include "calibration/bin_run.h"
#include "calibration/camera_run.h"
#include "calibration/laser_run.h"
#include "controller/cell_controller.h"
#include "controller/config_loader.h"
#include "controller/journal.h"
#include "controller/sim_rig.h"
#include "drivers/sim/sim_cell.h"
#include "io/sim_scan.h"
#include "perception/bin_locate.h"

using namespace cell;
using namespace cell::calib;

namespace {

Eigen::Vector3d unit(Rng& rng) { return Eigen::Vector3d(rng.normal(0, 1), rng.normal(0, 1), rng.normal(0, 1)).normalized(); }

const Pose kNominal = poseFromXyzAbc({0, 0, 0.05}, {0, 0, 0});
const Eigen::Vector3d kCentre(0.60, -0.36, 0.10);
constexpr double kRadius = 0.0125;

/// The truth for one trial: the nominal laser frame moved 5 mm and turned 2 deg at random.
Pose perturbed(Rng& rng, double mm = 5, double deg = 2) {
  Pose d = Pose::Identity();
  d.linear() = Eigen::AngleAxisd(deg2rad(deg), unit(rng)).toRotationMatrix();
  d.translation() = unit(rng) * mm * 1e-3;
  return kNominal * d;
}

std::string tempPath(const char* name) { return "/tmp/bincell_test_calib_" + std::to_string(::getpid()) + "_" + name; }

}  // namespace

TEST_CASE("Laser on the sphere: seeded sweeps with known answers are solved to the noise, from 5 mm and 2 deg off") {
  const std::vector<SphereView> views = planSphereViews(kCentre, kNominal, {});
  REQUIRE(views.size() == 19);
  int trials = 0;
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    Rng rng(seed);
    const Pose truth = perturbed(rng);
    const Eigen::Vector3d c_true = kCentre + unit(rng) * 0.004;
    std::vector<SphereObservation> obs =
        predictSphereObservations(views, truth, c_true, kRadius, LineGeometry{}, 40, 4, 1e-4, &rng);
    // 1 % gross outliers: points anywhere along their beams.
    for (auto& o : obs)
      if (rng.bernoulli(0.01)) o.p_L *= rng.uniform(0.8, 1.2);
    SolveOptions so;
    so.radius_m = kRadius;
    const LaserCalibration c = solveLaserSphere(obs, kNominal, kCentre, so);
    INFO("seed " << seed << ": " << c.reason);
    REQUIRE(c.ok);
    const Eigen::Vector3d dt = c.T_E_L.translation() - truth.translation();
    const Eigen::Vector3d dr = logRotation(c.T_E_L.linear() * truth.linear().transpose());
    // Within 5 reported sigmas on every parameter, and the sigmas are those of 0.1 mm noise on
    // tens of thousands of points (micrometres).
    for (int i = 0; i < 3; ++i) {
      CHECK(std::abs(dt[i]) <= 5 * c.sigmaTranslationM()[i]);
      CHECK(std::abs(dr[i]) <= 5 * c.sigmaRotationRad()[i]);
    }
    CHECK(c.sigmaTranslationM().maxCoeff() < 2e-5);
    CHECK(dt.norm() < 5e-5);
    CHECK((c.centre_B - c_true).norm() < 5e-5);
    // The range noise lies along the beam; off the sphere's normal only part of it shows.
    CHECK(c.rms_m > 0.5e-4);
    CHECK(c.rms_m < 1.05e-4);
    CHECK(c.inliers < c.points);  // the outliers were rejected
    ++trials;
  }
  CHECK(trials == 12);
}

TEST_CASE("Laser on the sphere: pose sets that cannot determine the frame are refused with the reason, not solved badly") {
  Rng rng(3);
  const Pose truth = perturbed(rng);
  SolveOptions so;
  so.radius_m = kRadius;
  SECTION("one orientation, the sphere seen from three places: the laser's offset and the sphere's centre trade") {
    std::vector<SphereView> views;
    for (double dx : {-0.05, 0.0, 0.05}) {
      ViewPlanOptions o;
      o.max_tilt_deg = 0;
      SphereView v = planSphereViews(kCentre + Eigen::Vector3d(dx, 0, 0), kNominal, o).front();
      views.push_back(v);
    }
    const auto obs = predictSphereObservations(views, truth, kCentre, kRadius, LineGeometry{}, 40, 4, 1e-4, &rng);
    REQUIRE(obs.size() > 300);
    const Conditioning pre = sphereConditioning(obs, kNominal, kCentre);
    CHECK(pre.condition > 1e8);
    const LaserCalibration c = solveLaserSphere(obs, kNominal, kCentre, so);
    CHECK_FALSE(c.ok);
    CHECK(c.reason.find("do not determine the laser's frame") != std::string::npos);
  }
  SECTION("every view at one stand-off: a turn about the laser's y looks like a shift along its x") {
    ViewPlanOptions o;
    o.standoff_spread = 0;
    const auto obs = predictSphereObservations(planSphereViews(kCentre, kNominal, o), truth, kCentre, kRadius, LineGeometry{}, 40,
                                               4, 1e-4, &rng);
    const LaserCalibration c = solveLaserSphere(obs, kNominal, kCentre, so);
    INFO(c.reason);
    CHECK_FALSE(c.ok);
    CHECK(c.reason.find("do not determine the laser's frame") != std::string::npos);
  }
  SECTION("the planned set is well conditioned") {
    const auto obs = predictSphereObservations(planSphereViews(kCentre, kNominal, {}), truth, kCentre, kRadius, LineGeometry{}, 15, 16);
    CHECK(sphereConditioning(obs, kNominal, kCentre).condition < LaserCalibrationConfig{}.max_condition / 5);
  }
  SECTION("too few points, and points that are not numbers") {
    auto obs = predictSphereObservations(planSphereViews(kCentre, kNominal, {}), truth, kCentre, kRadius, LineGeometry{}, 2, 200);
    REQUIRE(obs.size() < 100);
    const LaserCalibration c = solveLaserSphere(obs, kNominal, kCentre, so);
    CHECK_FALSE(c.ok);
    CHECK(c.reason.find("too few") != std::string::npos);
    std::vector<SphereObservation> nan(500);
    for (auto& o : nan) o.p_L = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    CHECK_FALSE(solveLaserSphere(nan, kNominal, kCentre, so).ok);
    Pose bad = kNominal;
    bad.translation().x() = std::numeric_limits<double>::infinity();
    CHECK_FALSE(solveLaserSphere(obs, bad, kCentre, so).ok);
  }
}

TEST_CASE("Laser on the sphere: the sphere's points are picked out of a sweep that also holds its post and the table") {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    Rng rng(seed);
    const Pose truth = perturbed(rng);
    const std::vector<SphereView> views = {planSphereViews(kCentre, kNominal, {})[static_cast<std::size_t>(seed)]};
    std::vector<SphereObservation> obs = predictSphereObservations(views, truth, kCentre, kRadius, LineGeometry{}, 150, 2, 1e-4, &rng);
    const std::size_t on_sphere = obs.size();
    // A post under the sphere and the table around it, as the points the laser would give.
    const Pose T_L_E = truth.inverse();
    for (int i = 0; i < 3000; ++i) {
      const Eigen::Vector3d p_B = i % 2 ? Eigen::Vector3d(kCentre + Eigen::Vector3d(rng.uniform(-0.004, 0.004), 0.004, -rng.uniform(0.011, 0.09)))
                                        : Eigen::Vector3d(kCentre + Eigen::Vector3d(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), -0.03));
      obs.push_back({views[0].start, T_L_E * (views[0].start.inverse() * p_B), 0});
    }
    Eigen::Vector3d c;
    const std::vector<std::size_t> in = sphereInliers(obs, kNominal, kCentre, kRadius, kRadius + 0.04, 0.002, &c);
    INFO("seed " << seed);
    std::size_t wrong = 0, post = 0;
    for (std::size_t i : in) {
      wrong += i >= on_sphere;
      post += i >= on_sphere && (i - on_sphere) % 2 == 1;
    }
    INFO("centre " << c.transpose() << " wrong " << wrong << " of them post " << post);
    CHECK(in.size() >= on_sphere * 95 / 100);
    CHECK(wrong < 100);  // only the post's points that touch the sphere
  }
}

TEST_CASE("Simulated cell: the sensors see with sim.commissioning's true frames, the robot is off by its repeatability per motion") {
  BinGeometry bin;
  FramesConfig frames;
  CameraConfig camera;
  camera.intrinsics.k = {64, 48, 60, 60, 31.5, 23.5, 0, 0, 0, 0, 0};
  ScannerConfig scanner;
  scanner.points_per_profile = 64;
  SimConfig sim;
  sim.range_noise_m = 0;
  sim.outlier_fraction = 0;
  sim.dark_matte.dropout = 0;
  SECTION("the config's frames unless true_frames is set") {
    sim::SimCell same(bin, frames, camera, scanner, sim);
    CHECK(same.frames().T_E_L.pose().isApprox(frames.T_E_L.pose()));
    sim.commissioning.true_frames = true;
    sim.commissioning.T_E_L = {{0.003, -0.002, 0.056}, {1, -1, 0.5}};
    sim.commissioning.T_B_bin = {{0.652, 0.001, 0.0}, {0.3, 0, 0}};
    sim::SimCell moved(bin, frames, camera, scanner, sim);
    CHECK(moved.frames().T_E_L.pose().isApprox(sim.commissioning.T_E_L.pose()));
    CHECK(moved.world().T_B_bin().isApprox(sim.commissioning.T_B_bin.pose()));
    // Straight down over the floor: the true laser sits 6 mm lower than the config says, so its
    // ranges are 6 mm shorter than the config's frame predicts.
    const Pose flange = poseFromXyzAbc({0.65, 0.0, 0.6}, {0, 0, 180});
    Rng rng(1);
    Profile p;
    moved.scanner().render(moved.world(), flange * moved.frames().T_E_L.pose(), rng, p);
    const std::size_t mid = p.size() / 2;
    REQUIRE(p.valid[mid]);
    const double nominal_range = 0.6 - frames.T_E_L.xyz_m[2];
    CHECK(p.z_m[mid] == Approx(nominal_range - 0.006).margin(2e-4));
  }
  SECTION("the sphere on its post is in the world") {
    sim.commissioning.sphere = true;
    sim::SimCell cell(bin, frames, camera, scanner, sim);
    REQUIRE(cell.world().spheres().size() == 1);
    sim::Hit hit;
    const Eigen::Vector3d c(sim.commissioning.sphere_centre_m[0], sim.commissioning.sphere_centre_m[1], sim.commissioning.sphere_centre_m[2]);
    REQUIRE(cell.world().raycast(c + Eigen::Vector3d(0, 0, 0.5), {0, 0, -1}, 1e-6, 2.0, hit));
    CHECK(hit.object == sim::kFixtureHit);
    CHECK(hit.p.z() == Approx(c.z() + sim.commissioning.sphere_radius_m).margin(1e-9));
    // Beside the sphere, over the post's foot: the post.
    REQUIRE(cell.world().raycast(c + Eigen::Vector3d(0.003, 0.003, -0.02) + Eigen::Vector3d(0.3, 0, 0), {-1, 0, 0}, 1e-6, 2.0, hit));
    CHECK(hit.object == sim::kFixtureHit);
    CHECK(hit.p.x() == Approx(c.x() + sim.commissioning.post_radius_m).margin(1e-9));
  }
  SECTION("repeatability: one offset per motion from rest, seeded, none when 0") {
    sim.commissioning.robot_accuracy_m = 1e-4;
    sim::SimCell cell(bin, frames, camera, scanner, sim);
    cell.generate(7);
    Pose p = poseFromXyzAbc({0.6, 0, 0.5}, {0, 0, 180});
    std::vector<Eigen::Vector3d> offsets;
    int64_t t = 0;
    for (int motion = 0; motion < 200; ++motion) {
      for (int i = 0; i < 5; ++i) cell.noteFlange(t += 4'000'000, p);  // at rest
      Eigen::Vector3d first{0, 0, 0};
      for (int i = 0; i < 10; ++i) {  // moving 1 mm per cycle
        p.translation().x() += 1e-3 * (motion % 2 ? 1 : -1);
        cell.noteFlange(t += 4'000'000, p);
        const Eigen::Vector3d off = cell.trueFlange(t, p).translation() - p.translation();
        if (i == 0) first = off;
        CHECK(off.isApprox(first));  // constant during the motion
      }
      offsets.push_back(first);
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
    for (const auto& o : offsets) mean += o / 200.0;
    for (const auto& o : offsets) sq += (o - mean).cwiseAbs2() / 199.0;
    for (int i = 0; i < 3; ++i) CHECK(std::sqrt(sq[i]) == Approx(1e-4).epsilon(0.2));
    CHECK((offsets[0] - offsets[1]).norm() > 0);
    sim.commissioning.robot_accuracy_m = 0;
    sim::SimCell exact(bin, frames, camera, scanner, sim);
    exact.noteFlange(0, p);
    CHECK(exact.trueFlange(1, p).isApprox(p));
  }
}

TEST_CASE("Laser calibration fragment: loads through the strict config loader and changes only what it says") {
  LaserRun run;
  run.ok = true;
  run.result.ok = true;
  run.result.T_E_L = poseFromXyzAbc({0.0012, -0.0034, 0.0517}, {0.7, -1.3, 0.2});
  run.result.centre_B = {0.6031, -0.3577, 0.1012};
  run.result.covariance.diagonal() << 1e-8, 2e-8, 3e-8, 4e-10, 9e-10, 1e-10, 1e-10, 1e-10, 1e-10;
  run.result.rms_m = 1e-4;
  const CellConfig base = loadConfig("", {});
  const std::string path = tempPath("laser.yaml");
  {
    std::ofstream out(path);
    out << laserFragment(run, base, "test");
  }
  const CellConfig cfg = loadConfig("", {}, {path});
  std::remove(path.c_str());
  CHECK(cfg.frames.T_E_L.pose().isApprox(run.result.T_E_L, 1e-7));
  CHECK(cfg.calibration.sphere.centre_m[0] == Approx(0.6031));
  CHECK(cfg.perception.uncertainty.scanner_translation_sigma_m == Approx(3e-5));
  CHECK(cfg.perception.uncertainty.scanner_rotation_sigma_deg == Approx(rad2deg(std::sqrt(3e-8))));
  CHECK(cfg.frames.T_E_C.pose().isApprox(base.frames.T_E_C.pose()));
  CHECK(cfg.bin.T_B_bin.pose().isApprox(base.bin.T_B_bin.pose()));
}

TEST_CASE("cell-calibrate laser in the simulated cell finds the true frame, verify passes with it and not with the old one") {
  CellConfig cfg = loadConfig("", {"sim.lockstep=true", "sim.objects=0", "logging.level=warn", "calibration.laser.azimuths=2"});
  const Pose nominal = cfg.frames.T_E_L.pose();
  const Pose truth = nominal * poseFromXyzAbc({0.004, -0.003, 0.002}, {1.5, -1.0, 0.8});
  SimCommissioning& sc = cfg.sim.commissioning;
  sc.true_frames = true;
  sc.T_E_L = PoseConfig::of(truth);
  sc.sphere = true;
  sc.sphere_centre_m = {0.603, -0.357, 0.102};
  sc.robot_accuracy_m = 1e-5;
  cfg.perception.uncertainty.repeatability_m = 1e-5;
  LaserRun run;
  {
    SimRig rig(cfg);
    rig.start(1);
    CellWait wait(rig.clock());
    run = calibrateLaser(rig.devices(), cfg, wait);
    rig.stop();
  }
  INFO(run.error);
  REQUIRE(run.ok);
  CHECK(run.views.size() >= 9);
  CHECK((run.result.T_E_L.translation() - truth.translation()).norm() < 1e-4);
  CHECK(rad2deg(logRotation(run.result.T_E_L.linear() * truth.linear().transpose()).norm()) < 0.02);
  CHECK((run.result.centre_B - Eigen::Vector3d(0.603, -0.357, 0.102)).norm() < 1e-4);
  // The fragment, as an overlay: verify with it passes; with the old frame it shows the drift.
  const std::string path = tempPath("run.yaml");
  {
    std::ofstream out(path);
    out << laserFragment(run, cfg, "test");
  }
  CellConfig calibrated = loadConfig("", {}, {path});
  std::remove(path.c_str());
  calibrated.sim = cfg.sim;
  calibrated.controller = cfg.controller;
  calibrated.logging = cfg.logging;
  auto verify = [](const CellConfig& c) {
    SimRig rig(c);
    rig.start(2);
    CellWait wait(rig.clock());
    LaserRun v = verifyLaser(rig.devices(), c, wait);
    rig.stop();
    return v;
  };
  const LaserRun good = verify(calibrated);
  INFO(good.error);
  REQUIRE(good.ok);
  CHECK(good.views.size() == 3);
  CHECK(good.drift_m < 1e-4);
  CellConfig old = calibrated;
  old.frames = cfg.frames;
  const LaserRun bad = verify(old);
  REQUIRE(bad.ok);
  CHECK(bad.drift_m > 2e-3);
}

TEST_CASE("Bin located from its own scan: a bin moved by a few millimetres and degrees is found, and a bin in place is not moved") {
  struct Case {
    PoseConfig moved;
    uint64_t seed;
  };
  const std::vector<Case> cases = {
      {{{0.0, 0.0, 0.0}, {0, 0, 0}}, 1},
      {{{0.004, -0.003, 0.002}, {1.5, 0.4, -0.3}}, 2},
      {{{-0.005, 0.002, -0.001}, {-2.0, -0.5, 0.5}}, 3},
      {{{0.002, 0.005, 0.0}, {0.8, 0.0, 0.0}}, 4},
  };
  for (const Case& c : cases) {
    CellConfig cfg = loadConfig("", {"sim.objects=20", "sim.mix=mixed"});
    SimCommissioning& sc = cfg.sim.commissioning;
    sc.true_frames = true;
    sc.T_E_L = cfg.frames.T_E_L;
    sc.T_E_C = cfg.frames.T_E_C;
    const Pose truth = cfg.bin.T_B_bin.pose() * c.moved.pose();
    sc.T_B_bin = PoseConfig::of(truth);
    sim::SimCell cell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
    cell.generate(c.seed);
    Rng rng(c.seed);
    const io::SimScanResult scan = io::simulateScan(cell, cfg, rng);
    const perception::BinLocation loc = perception::locateBin(scan.cloud, cfg.bin);
    INFO("seed " << c.seed << ": " << loc.reason);
    REQUIRE(loc.ok);
    const double trans = (loc.T_B_bin.translation() - truth.translation()).norm();
    const double rot = rad2deg(Eigen::AngleAxisd(loc.T_B_bin.linear().transpose() * truth.linear()).angle());
    INFO("found " << trans * 1e3 << " mm, " << rot << " deg off; moved " << loc.moved_m * 1e3 << " mm, " << loc.moved_deg << " deg");
    CHECK(trans < 5e-4);
    CHECK(rot < 0.1);
    CHECK(loc.inner_size_m[0] == Approx(cfg.bin.inner_size_m[0]).margin(1e-3));
    CHECK(loc.inner_size_m[1] == Approx(cfg.bin.inner_size_m[1]).margin(1e-3));
    const bool moved = c.moved.pose().translation().norm() > 0 || c.moved.abc_deg[0] != 0;
    if (moved) CHECK(loc.moved_m > 2e-3);
    else CHECK(loc.moved_m < 1e-3);
    // The fragment through the strict loader: the bin as found, nothing else changed.
    calib::BinRun run;
    run.ok = true;
    run.location = loc;
    const std::string path = tempPath("bin.yaml");
    {
      std::ofstream out(path);
      out << calib::binFragment(run, "test");
    }
    const CellConfig loaded = loadConfig("", {}, {path});
    std::remove(path.c_str());
    CHECK(loaded.bin.T_B_bin.pose().isApprox(loc.T_B_bin, 1e-7));
    CHECK(loaded.bin.inner_size_m[1] == Approx(loc.inner_size_m[1]));
    CHECK(loaded.frames.T_E_L.pose().isApprox(cfg.frames.T_E_L.pose()));
  }
}

TEST_CASE("cell-calibrate bin through the simulated rig: the arm sweeps the bin, the moved bin is located and its report and fragment say so") {
  spdlog::set_level(spdlog::level::warn);
  CellConfig cfg = loadConfig("", {"sim.objects=12", "sim.mix=mixed", "sim.lockstep=true"});
  SimCommissioning& sc = cfg.sim.commissioning;
  sc.true_frames = true;
  sc.T_E_L = cfg.frames.T_E_L;
  sc.T_E_C = cfg.frames.T_E_C;
  const PoseConfig moved{{0.003, -0.004, 0.0}, {1.2, 0.0, 0.0}};
  const Pose truth = cfg.bin.T_B_bin.pose() * moved.pose();
  sc.T_B_bin = PoseConfig::of(truth);
  calib::BinRun run;
  {
    SimRig rig(cfg);
    rig.start(5);
    CellWait wait(rig.clock());
    run = calib::locateBinOnCell(rig.devices(), cfg, wait);
    rig.stop();
    CHECK(rig.counters().transit_collisions == 0);  // the sweep kept the rod off the walls
  }
  INFO(run.error << " / " << run.location.reason);
  REQUIRE(run.ok);
  const perception::BinLocation& loc = run.location;
  CHECK((loc.T_B_bin.translation() - truth.translation()).norm() < 5e-4);
  CHECK(rad2deg(Eigen::AngleAxisd(loc.T_B_bin.linear().transpose() * truth.linear()).angle()) < 0.1);
  CHECK(loc.moved_m > 3e-3);
  CHECK(run.duration_ns > 0);
  const nlohmann::json rep = run.report();
  CHECK(rep.value("ok", false));
  const std::string path = tempPath("bin_rig.yaml");
  {
    std::ofstream out(path);
    out << calib::binFragment(run, "test");
  }
  const CellConfig loaded = loadConfig("", {}, {path});
  std::remove(path.c_str());
  CHECK(loaded.bin.T_B_bin.pose().isApprox(loc.T_B_bin, 1e-7));
}

namespace {
// A lockstep simulated cell of `objects` whose bin stands `moved` (in the bin's frame) off
// where the config says, the sensors' frames as configured; an empty journal `journal`.
CellConfig movedBinCell(const PoseConfig& moved, int objects, const char* journal) {
  CellConfig cfg = loadConfig("", {"sim.lockstep=true", "sim.objects=" + std::to_string(objects), "logging.level=warn"});
  cfg.controller.journal = tempPath(journal);
  cfg.controller.control_socket = "";
  std::remove(cfg.controller.journal.c_str());
  SimCommissioning& sc = cfg.sim.commissioning;
  sc.true_frames = true;
  sc.T_E_L = cfg.frames.T_E_L;
  sc.T_E_C = cfg.frames.T_E_C;
  sc.T_B_bin = PoseConfig::of(cfg.bin.T_B_bin.pose() * moved.pose());
  return cfg;
}
}  // namespace

TEST_CASE("The controller locates the bin on each fresh scan: without an operator to hold for, a moved bin stops the cell before a pick, one in place is picked") {
  spdlog::set_level(spdlog::level::warn);
  auto run = [](const PoseConfig& moved, int objects, CellStats& st) {
    const CellConfig cfg = movedBinCell(moved, objects, "journal.jsonl");
    SimRig rig(cfg);
    rig.start(5);
    State s;
    {
      Journal journal(cfg.controller.journal);
      CellController ctl(cfg, rig.devices(), journal);
      std::atomic<bool> stop{false};
      s = ctl.run(stop);
      st = ctl.stats();
    }
    rig.stop();
    std::remove(cfg.controller.journal.c_str());
    return s;
  };
  CellStats moved;
  CHECK(run({{0.006, -0.002, 0.0}, {0.5, 0, 0}}, 5, moved) == State::Fault);
  INFO(moved.fault);
  CHECK(moved.fault.find("the bin has moved") != std::string::npos);
  CHECK(moved.picked == 0);
  CHECK(moved.pick_attempts == 0);
  CHECK(moved.bin_moved_m > 0.005);
  CellStats turned;
  CHECK(run({{0, 0, 0}, {1.5, 0, 0}}, 5, turned) == State::Fault);
  CHECK(turned.bin_moved_deg == Approx(1.5).margin(0.05));
  CellStats in_place;
  CHECK(run({{0, 0, 0}, {0, 0, 0}}, 3, in_place) == State::Done);
  CHECK(in_place.picked == 3);
  CHECK(in_place.bin_moved_m >= 0);
  CHECK(in_place.bin_moved_m < 1e-3);
}

TEST_CASE("A moved bin holds the cell (Paused, the pause set, with where it was found), put back and resumed, the cell scans afresh and empties it") {
  spdlog::set_level(spdlog::level::warn);
  const CellConfig cfg = movedBinCell({{0.006, -0.002, 0.0}, {0.5, 0, 0}}, 3, "journal_hold.jsonl");
  const Pose nominal = cfg.bin.T_B_bin.pose();
  SimRig rig(cfg);
  rig.start(5);
  std::mutex m;
  std::vector<std::pair<State, std::string>> seen;
  CellObserver obs;
  obs.on_transition = [&](State, State to, const std::string& why) {
    std::lock_guard<std::mutex> lock(m);
    seen.emplace_back(to, why);
  };
  State s;
  CellStats st;
  bool held = false;
  {
    Journal journal(cfg.controller.journal);
    CellController ctl(cfg, rig.devices(), journal, obs);
    std::atomic<bool> stop{false}, pause{false};
    CellController::Controls controls;
    controls.pause = &pause;
    std::thread operator_([&] {
      // Bounded by the run itself: the cell holds (or ends) after its first scan.
      while (ctl.state() != State::Paused && ctl.state() != State::Fault && ctl.state() != State::Done)
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      held = ctl.state() == State::Paused && pause.load();
      {
        std::lock_guard lock(rig.cell().mutex());
        rig.cell().world().moveBin(nominal);  // the operator pushes it back
      }
      pause.store(false);  // cellctl resume
    });
    s = ctl.run(stop, controls);
    operator_.join();
    st = ctl.stats();
  }
  rig.stop();
  std::remove(cfg.controller.journal.c_str());
  CHECK(held);
  bool said = false;
  for (const auto& [to, why] : seen)
    if (to == State::Paused) said = said || (why.find("the bin has moved") != std::string::npos && why.find("held") != std::string::npos);
  CHECK(said);
  CHECK(s == State::Done);
  CHECK(st.fault.empty());
  CHECK(st.picked == 3);
  CHECK(st.bin_moved_m >= 0);
  CHECK(st.bin_moved_m < 1e-3);  // located in place on the scan after the resume
}

namespace {

/// Board corners as a camera with `k` at T_B_E * T_E_C sees a board at T_B_board, with noise.
BoardImage boardImage(const Pose& T_B_E, const Pose& T_E_C, const Pose& T_B_board, const CameraIntrinsics& k, int cx, int cy,
                      double sq, double noise_px, Rng& rng) {
  const CameraModel m(k);
  BoardImage im;
  im.T_B_E = T_B_E;
  const Pose T_C_board = (T_B_E * T_E_C).inverse() * T_B_board;
  for (int j = 0; j < cy; ++j)
    for (int i = 0; i < cx; ++i) {
      const auto uv = m.project(T_C_board * Eigen::Vector3d(i * sq, j * sq, 0));
      REQUIRE(uv);
      im.corners.push_back(*uv + Eigen::Vector2d(rng.normal(0, noise_px), rng.normal(0, noise_px)));
    }
  return im;
}

/// A seeded camera frame near the config's and 14 views of the board (two straight down, rings
/// at 15 and 30 deg), the corners with `noise_px`; the flange each image was taken at is off
/// the reported one by `arm_sigma_m` per axis.
std::vector<BoardImage> boardViews(Rng& rng, Pose& T_E_C, const Pose& T_B_board, const CameraIntrinsics& k, double noise_px,
                                   double arm_sigma_m = 0) {
  const Eigen::Vector3d middle = T_B_board * Eigen::Vector3d(0.08, 0.05, 0);
  T_E_C = poseFromXyzAbc({0, 0.10, 0.05}, {0, 0, 0}) * Pose(Eigen::AngleAxisd(deg2rad(2), unit(rng)) * Eigen::Translation3d(unit(rng) * 0.005));
  std::vector<BoardImage> images;
  for (int v = 0; v < 14; ++v) {
    const double tilt = v < 2 ? 0.0 : (v < 8 ? 15.0 : 30.0), az = 60.0 * v;
    const Eigen::Vector3d dir(std::sin(deg2rad(tilt)) * std::cos(deg2rad(az)), std::sin(deg2rad(tilt)) * std::sin(deg2rad(az)),
                              -std::cos(deg2rad(tilt)));
    Pose T_B_C = Pose::Identity();
    T_B_C.linear() = Eigen::AngleAxisd(deg2rad(20.0 * (v % 3) - 20 + (v == 1 ? 90 : 0)), dir).toRotationMatrix() *
                     Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(0, 0, -1), dir).toRotationMatrix() * rotationFromAbc(0, 0, kPi);
    T_B_C.translation() = middle - dir * rng.uniform(0.47, 0.63);
    const Pose reported = T_B_C * T_E_C.inverse();
    Pose taken = reported;
    if (arm_sigma_m > 0) taken.translation() += Eigen::Vector3d(rng.normal(0, arm_sigma_m), rng.normal(0, arm_sigma_m), rng.normal(0, arm_sigma_m));
    images.push_back(boardImage(taken, T_E_C, T_B_board, k, 9, 6, 0.02, noise_px, rng));
    images.back().T_B_E = reported;
  }
  return images;
}

}  // namespace

TEST_CASE("Camera on the board: seeded images with known answers give the intrinsics and T_E_C, one orientation is refused") {
  CameraIntrinsics k;
  k.k1 = -0.05;
  k.k2 = 0.01;
  const Pose T_B_board = poseFromXyzAbc({0.57, -0.05, 0.002}, {0, 0, 0});
  const Eigen::Vector3d middle = T_B_board * Eigen::Vector3d(0.08, 0.05, 0);
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    Rng rng(seed);
    Pose T_E_C;
    const std::vector<BoardImage> images = boardViews(rng, T_E_C, T_B_board, k, 0.05);
    CameraIntrinsics start = k;
    start.fx *= 1.01;
    start.fy *= 1.01;
    const CameraCalibration c = solveCamera(images, 9, 6, 0.02, start);
    INFO("seed " << seed << ": " << c.reason);
    REQUIRE(c.ok);
    CHECK(std::abs(c.intrinsics.fx - k.fx) / k.fx < 1e-3);
    CHECK(std::abs(c.intrinsics.fy - k.fy) / k.fy < 1e-3);
    CHECK((c.T_E_C.translation() - T_E_C.translation()).norm() < 3e-4);
    CHECK(rad2deg(Eigen::AngleAxisd(c.T_E_C.linear().transpose() * T_E_C.linear()).angle()) < 0.05);
    CHECK(c.rms_px < 0.1);
    CHECK(c.per_image_rms_px.size() == images.size());
    // The reported 1-sigma (a bootstrap of the whole solution) holds the intrinsics' share, which the
    // corners' own (the Jacobian's, the intrinsics taken as exact) leaves out: never below it,
    // and the error is within 4 sigma on every axis.
    const Eigen::Vector3d et = c.T_E_C.translation() - T_E_C.translation();
    const Eigen::Vector3d er = logRotation(c.T_E_C.linear() * T_E_C.linear().transpose());
    for (int a = 0; a < 3; ++a) {
      INFO("axis " << a);
      CHECK(c.sigma_translation_m[a] >= c.corner_sigma_translation_m[a]);
      CHECK(c.sigma_rotation_rad[a] >= c.corner_sigma_rotation_rad[a]);
      CHECK(std::abs(et[a]) < 4 * c.sigma_translation_m[a]);
      CHECK(std::abs(er[a]) < 4 * c.sigma_rotation_rad[a]);
    }
    // One orientation seen from several places: refused.
    std::vector<BoardImage> shifted;
    for (int v = 0; v < 8; ++v) {
      Pose T_B_C = poseFromXyzAbc(middle + Eigen::Vector3d(0.02 * (v % 3), 0.02 * (v / 3), 0.5), {0, 0, 180});
      shifted.push_back(boardImage(T_B_C * T_E_C.inverse(), T_E_C, T_B_board, k, 9, 6, 0.02, 0.05, rng));
    }
    const CameraCalibration bad = solveCamera(shifted, 9, 6, 0.02, start);
    CHECK_FALSE(bad.ok);
    CHECK(bad.reason.find("do not determine T_E_C") != std::string::npos);
  }
  CHECK_FALSE(solveCamera({}, 9, 6, 0.02, k).ok);
  // An arm repeatability that is not a number, infinite, negative or absurd is refused with the
  // reason, before any solving.
  Rng rng(3);
  Pose T_E_C;
  const std::vector<BoardImage> images = boardViews(rng, T_E_C, T_B_board, k, 0.05);
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity(), -1e-5, 1e300}) {
    CameraSigmaModel sm;
    sm.robot_sigma_m = bad;
    const CameraCalibration c = solveCamera(images, 9, 6, 0.02, k, sm);
    INFO("robot_sigma_m " << bad);
    CHECK_FALSE(c.ok);
    CHECK(c.reason.find("repeatability") != std::string::npos);
  }
}

TEST_CASE("A board's corners found either way round run the way the frames predict - however far off the prediction lies (seeded)") {
  // 9 x 6 grids turned any way in the image, found reversed or not; the prediction turned by up
  // to 20 deg and moved by up to two board lengths (a rough board pose): the order comes back.
  Rng rng(29);
  for (int t = 0; t < 2000; ++t) {
    const double a = rng.uniform(-kPi, kPi), step = rng.uniform(20, 80);
    const Eigen::Rotation2Dd R(a);
    const Eigen::Vector2d o(rng.uniform(300, 2100), rng.uniform(300, 1700));
    std::vector<Eigen::Vector2d> truth;
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 9; ++i) truth.push_back(o + R * Eigen::Vector2d(i * step, j * step));
    std::vector<Eigen::Vector2d> found = truth;
    const bool reversed = rng.bernoulli(0.5);
    if (reversed) std::reverse(found.begin(), found.end());
    const Eigen::Rotation2Dd off(deg2rad(rng.uniform(-20, 20)));
    const Eigen::Vector2d shift(rng.uniform(-16, 16) * step, rng.uniform(-16, 16) * step);
    const Eigen::Vector2d first = truth.front() + shift, last = first + off * (truth.back() - truth.front());
    orientCorners(found, first, last);
    INFO("trial " << t << " reversed " << reversed);
    REQUIRE(found == truth);
  }
}

TEST_CASE("The camera's reported 1-sigma agrees with the spread of seeded calibrations with corner noise and the arm's error") {
  // 16 seeded calibrations, each with its own camera frame, corner noise 0.05 px and the flange
  // off its reported pose by 0.02 mm per axis at each image (the arm's repeatability, stated to
  // the solver): per parameter, the RMS of the errors against the RMS of the reported sigmas.
  CameraIntrinsics k;
  k.k1 = -0.05;
  k.k2 = 0.01;
  const Pose T_B_board = poseFromXyzAbc({0.57, -0.05, 0.002}, {0, 0, 0});
  constexpr double kArm = 2e-5;
  constexpr int kSeeds = 16;
  Eigen::Matrix<double, 6, 1> err2 = Eigen::Matrix<double, 6, 1>::Zero(), sig2 = err2, corner2 = err2;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    Rng rng(seed * 101 + 7);
    Pose T_E_C;
    const std::vector<BoardImage> images = boardViews(rng, T_E_C, T_B_board, k, 0.05, kArm);
    CameraIntrinsics start = k;
    start.fx *= 1.01;
    start.fy *= 1.01;
    CameraSigmaModel sm;
    sm.robot_sigma_m = kArm;
    sm.replicates = 20;
    sm.seed = seed;
    const CameraCalibration c = solveCamera(images, 9, 6, 0.02, start, sm);
    INFO("seed " << seed << ": " << c.reason);
    REQUIRE(c.ok);
    CHECK(c.sigma_replicates == sm.replicates);  // every replicate solved: the sigma is the bootstrap's
    Eigen::Matrix<double, 6, 1> e, sg, cs;
    e << logRotation(c.T_E_C.linear() * T_E_C.linear().transpose()), c.T_E_C.translation() - T_E_C.translation();
    sg << c.sigma_rotation_rad, c.sigma_translation_m;
    cs << c.corner_sigma_rotation_rad, c.corner_sigma_translation_m;
    err2 += e.cwiseAbs2();
    sig2 += sg.cwiseAbs2();
    corner2 += cs.cwiseAbs2();
  }
  const Eigen::Matrix<double, 6, 1> ratio = err2.cwiseSqrt().cwiseQuotient(sig2.cwiseSqrt());
  const Eigen::Matrix<double, 6, 1> corner_ratio = err2.cwiseSqrt().cwiseQuotient(corner2.cwiseSqrt());
  // 16 samples give the spread to about 18 %: within a factor 1.6 either way on every parameter,
  // where the corners' own sigma (the Jacobian's, the intrinsics exact, no arm) is far too small.
  for (int i = 0; i < 6; ++i) {
    INFO("parameter " << i << " (rotation x y z, translation x y z): observed / reported " << ratio[i] << ", against the corners' own "
                      << corner_ratio[i]);
    CHECK(ratio[i] > 1 / 1.6);
    CHECK(ratio[i] < 1.6);
  }
  CHECK(corner_ratio.maxCoeff() > 3);
}

TEST_CASE("cell-calibrate camera in the simulated cell: the chessboard on the bin's floor gives T_E_C and the focal length") {
  spdlog::set_level(spdlog::level::warn);
  CellConfig cfg = loadConfig("", {"sim.lockstep=true", "sim.objects=0", "logging.level=warn", "calibration.camera.azimuths=4"});
  const Pose truth = cfg.frames.T_E_C.pose() * poseFromXyzAbc({0.003, -0.003, 0.002}, {1.2, -0.8, 0.9});
  SimCommissioning& sc = cfg.sim.commissioning;
  sc.true_frames = true;
  sc.T_E_C = PoseConfig::of(truth);
  sc.true_intrinsics = true;
  sc.intrinsics = cfg.camera.intrinsics;
  sc.board = true;
  const CameraIntrinsics k_true = cfg.camera.intrinsics.k;
  cfg.camera.intrinsics.k.fx *= 1.01;
  cfg.camera.intrinsics.k.fy *= 1.01;
  CameraRun run;
  {
    SimRig rig(cfg);
    rig.start(1);
    CellWait wait(rig.clock());
    run = calibrateCamera(rig.devices(), cfg, wait);
    rig.stop();
  }
  INFO(run.error);
  REQUIRE(run.ok);
  // Every planned view is taken, or one near it where the planned one is out of reach, at the
  // wrist's singularity, by a wall or with the board not whole in the image.
  INFO("left out: " << run.rejected.size() << (run.rejected.empty() ? "" : ", the first: " + run.rejected.front()));
  CHECK(run.rejected.empty());
  CHECK(run.views == 2 + 2 * cfg.calibration.camera.azimuths);
  CHECK(std::abs(run.result.intrinsics.fx - k_true.fx) / k_true.fx < 1e-3);
  CHECK((run.result.T_E_C.translation() - truth.translation()).norm() < 5e-4);
  CHECK(rad2deg(Eigen::AngleAxisd(run.result.T_E_C.linear().transpose() * truth.linear()).angle()) < 0.1);
  // The 1-sigma is the bootstrap's, every replicate solved, and the report says how many.
  CHECK(run.result.sigma_replicates == cfg.calibration.camera.bootstrap);
  CHECK(run.report()["sigma_replicates"].get<int>() == cfg.calibration.camera.bootstrap);
  // The fragment through the strict loader.
  const std::string path = tempPath("camera.yaml");
  {
    std::ofstream out(path);
    out << cameraFragment(run, "test");
  }
  const CellConfig loaded = loadConfig("", {}, {path});
  std::remove(path.c_str());
  CHECK(loaded.frames.T_E_C.pose().isApprox(run.result.T_E_C, 1e-7));
  CHECK(loaded.camera.intrinsics.k.fx == Approx(run.result.intrinsics.fx));
  // The bootstrap's sigma goes into the uncertainty model (RMS over the axes).
  CHECK(run.result.sigma_translation_m.minCoeff() > 0);
  CHECK(loaded.perception.uncertainty.camera_translation_sigma_m == Approx(std::sqrt(run.result.sigma_translation_m.squaredNorm() / 3)));
  CHECK(loaded.perception.uncertainty.camera_rotation_sigma_deg == Approx(rad2deg(std::sqrt(run.result.sigma_rotation_rad.squaredNorm() / 3))));
  CHECK(loaded.perception.uncertainty.scanner_translation_sigma_m == Approx(cfg.perception.uncertainty.scanner_translation_sigma_m));
  CHECK(loaded.frames.T_E_L.pose().isApprox(cfg.frames.T_E_L.pose()));
}
