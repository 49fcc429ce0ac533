// bench-calibration: cell-calibrate laser, repeated in the simulated cell (lockstep) with the
// laser's true frame off the config's by a seeded error of --offset-mm and --offset-deg, the
// sphere off its configured place, and the robot off by its repeatability on every motion;
// and the bin located from its scan, placed off its configured pose by the same offsets.
// Reports how far the solutions lie from the truth, and how the reported 1-sigma figures
// agree with the spread over the repetitions, as JSON.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "calibration/camera_run.h"
#include "calibration/laser_run.h"
#include "common/cli.h"
#include "common/rng.h"
#include "controller/config_loader.h"
#include "controller/sim_rig.h"
#include "io/output_path.h"
#include "io/sim_scan.h"
#include "perception/bin_locate.h"

using namespace cell;

namespace {

Eigen::Vector3d randomUnit(Rng& rng) {
  return Eigen::Vector3d(rng.normal(0, 1), rng.normal(0, 1), rng.normal(0, 1)).normalized();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int toolMain(int argc, char** argv) {
  cli::Command cmd("bench-calibration",
                   "Repeats cell-calibrate laser in the simulated cell from seeded wrong starts; the errors against the truth "
                   "and the agreement of the reported sigmas with the spread, as JSON.");
  cmd.withConfig();
  int reps = 20;
  double offset_mm = 5, offset_deg = 2, sphere_offset_mm = 5;
  // The KR 5 arc's pose repeatability is +-0.04 mm (ISO 9283: mean distance + 3 sigma), about
  // 0.011 mm per axis for a Gaussian error.
  double repeatability_mm = 0.011;
  std::uint64_t seed0 = 1;
  std::string json_out, what = "all";
  cmd.option("--reps", reps, "repetitions", {2, 1000});
  cmd.option("--seed", seed0, "seed of the first repetition", {0, 9.2e18, false});
  cmd.option("--offset-mm", offset_mm, "the config's T_E_L is this far off the truth", {0, 50});
  cmd.option("--offset-deg", offset_deg, "... and turned this much", {0, 10});
  cmd.option("--sphere-offset-mm", sphere_offset_mm, "the sphere stands this far from its configured centre", {0, 30});
  cmd.option("--repeatability-mm", repeatability_mm,
             "the simulated robot's error per motion, 1 sigma per axis (the config's perception.uncertainty.repeatability_m "
             "is set to it: the integrator states the robot's figure)",
             {0, 1});
  cmd.choice("--what", what, "which calibrations", {"all", "laser", "camera", "bin"});
  cmd.path("--json", json_out, "write the figures here", cli::PathKind::Output, cli::Need::Required);
  cmd.parse(argc, argv);
  CommonArgs common = cmd.common();
  common.overrides.push_back("sim.lockstep=true");
  common.overrides.push_back("sim.objects=0");
  if (common.log_level.empty()) common.overrides.push_back("logging.level=warn");
  const CellConfig base = loadConfigOrExit(common, "bench-calibration");
  const auto wall0 = std::chrono::steady_clock::now();

  std::vector<double> trans_err, rot_err, rms, durations;
  std::vector<Eigen::Matrix<double, 6, 1>> err;    // rotation (rad) then translation (m), as the solver's parameters
  std::vector<Eigen::Matrix<double, 6, 1>> sigma;  // reported 1-sigma of the same
  nlohmann::json per_rep = nlohmann::json::array();
  int failed = 0;
  uint64_t wall_contacts = 0;  // the rod or the cup against a wall anywhere on the arm's way (the simulated cell watches)
  for (int r = 0; r < reps && (what == "all" || what == "laser"); ++r) {
    const uint64_t seed = seed0 + static_cast<uint64_t>(r);
    Rng rng(seed * 7919 + 17);
    CellConfig cfg = base;
    // The truth: the configured frame moved and turned by the offsets, in random directions.
    const Pose nominal = cfg.frames.T_E_L.pose();
    Pose delta = Pose::Identity();
    delta.linear() = Eigen::AngleAxisd(deg2rad(offset_deg), randomUnit(rng)).toRotationMatrix();
    delta.translation() = randomUnit(rng) * offset_mm * 1e-3;
    const Pose truth = nominal * delta;
    SimCommissioning& sc = cfg.sim.commissioning;
    sc.true_frames = true;
    sc.T_E_L = PoseConfig::of(truth);
    sc.T_E_C = cfg.frames.T_E_C;
    sc.T_B_bin = cfg.bin.T_B_bin;
    sc.sphere = true;
    sc.sphere_radius_m = cfg.calibration.sphere.radius_m;
    const Eigen::Vector3d c_true =
        Eigen::Vector3d(cfg.calibration.sphere.centre_m[0], cfg.calibration.sphere.centre_m[1], cfg.calibration.sphere.centre_m[2]) +
        randomUnit(rng) * sphere_offset_mm * 1e-3;
    sc.sphere_centre_m = {c_true.x(), c_true.y(), c_true.z()};
    sc.robot_accuracy_m = repeatability_mm * 1e-3;
    cfg.perception.uncertainty.repeatability_m = repeatability_mm * 1e-3;

    SimRig rig(cfg);
    rig.start(seed);
    CellWait wait(rig.clock());
    const calib::LaserRun run = calib::calibrateLaser(rig.devices(), cfg, wait);
    rig.stop();
    wall_contacts += rig.counters().transit_collisions;
    nlohmann::json jr = {{"seed", seed}, {"ok", run.ok}};
    if (!run.ok) {
      ++failed;
      jr["error"] = run.error;
      per_rep.push_back(jr);
      std::fprintf(stderr, "bench-calibration: seed %llu: %s\n", static_cast<unsigned long long>(seed), run.error.c_str());
      continue;
    }
    const calib::LaserCalibration& c = run.result;
    Eigen::Matrix<double, 6, 1> e, s;
    e.head<3>() = calib::logRotation(c.T_E_L.linear() * truth.linear().transpose());
    e.tail<3>() = c.T_E_L.translation() - truth.translation();
    s.head<3>() = c.sigmaRotationRad();
    s.tail<3>() = c.sigmaTranslationM();
    err.push_back(e);
    sigma.push_back(s);
    trans_err.push_back(e.tail<3>().norm() * 1e3);
    rot_err.push_back(rad2deg(e.head<3>().norm()));
    rms.push_back(c.rms_m * 1e3);
    durations.push_back(static_cast<double>(run.duration_ns) * 1e-9);
    jr["trans_err_mm"] = trans_err.back();
    jr["rot_err_deg"] = rot_err.back();
    jr["sphere_err_mm"] = (c.centre_B - c_true).norm() * 1e3;
    jr["residual_rms_mm"] = rms.back();
    jr["views"] = run.views.size();
    jr["inliers"] = c.inliers;
    jr["condition"] = c.condition;
    jr["duration_s"] = durations.back();
    per_rep.push_back(jr);
    std::fprintf(stderr, "bench-calibration: seed %llu: %.4f mm, %.5f deg off the truth (%zu views, %.1f s)\n",
                 static_cast<unsigned long long>(seed), trans_err.back(), rot_err.back(), run.views.size(), durations.back());
  }
  // Agreement: per parameter, the RMS of the errors over the repetitions against the RMS of
  // the reported sigmas; the worst ratio (either way) over the six.
  auto agreement = [](const std::vector<Eigen::Matrix<double, 6, 1>>& errs, const std::vector<Eigen::Matrix<double, 6, 1>>& sigmas,
                      double& worst) {
    const char* names[6] = {"rot_x", "rot_y", "rot_z", "x", "y", "z"};
    nlohmann::json out = nlohmann::json::object();
    worst = 0;
    const double n = static_cast<double>(errs.size());
    for (int i = 0; i < 6 && !errs.empty(); ++i) {
      double se = 0, ss = 0;
      for (std::size_t k = 0; k < errs.size(); ++k) {
        se += errs[k][i] * errs[k][i];
        ss += sigmas[k][i] * sigmas[k][i];
      }
      const double observed = std::sqrt(se / n), reported = std::sqrt(ss / n);
      const double ratio = std::max(observed / reported, reported / observed);
      worst = std::max(worst, ratio);
      const double unit = i < 3 ? rad2deg(1.0) : 1e3;
      out[names[i]] = {{"observed", observed * unit}, {"reported", reported * unit}, {"ratio", ratio}, {"unit", i < 3 ? "deg" : "mm"}};
    }
    return out;
  };
  double worst_ratio = 0;
  const nlohmann::json agree = agreement(err, sigma, worst_ratio);
  // The bin: the scan the controller makes of a bin of 20 mixed objects placed off its
  // configured pose by the offsets (rendered offline, the same sweep and sensor), located.
  std::vector<double> bin_trans, bin_rot, bin_size;
  nlohmann::json per_bin = nlohmann::json::array();
  for (int r = 0; r < reps && (what == "all" || what == "bin"); ++r) {
    const uint64_t seed = seed0 + static_cast<uint64_t>(r);
    Rng rng(seed * 104729 + 3);
    CellConfig cfg = base;
    cfg.sim.objects = 20;
    cfg.sim.mix = "mixed";
    Pose delta = Pose::Identity();
    // A bin on the floor: turned about its vertical (a forklift's error) and tilted a little.
    const Eigen::Vector3d axis = Eigen::Vector3d(rng.normal(0, 0.15), rng.normal(0, 0.15), 1).normalized();
    delta.linear() = Eigen::AngleAxisd(deg2rad(offset_deg) * (rng.bernoulli(0.5) ? 1 : -1), axis).toRotationMatrix();
    const Eigen::Vector3d dir = randomUnit(rng);
    delta.translation() = Eigen::Vector3d(dir.x(), dir.y(), 0.2 * dir.z()).normalized() * offset_mm * 1e-3;
    const Pose truth = cfg.bin.T_B_bin.pose() * delta;
    SimCommissioning& sc = cfg.sim.commissioning;
    sc.true_frames = true;
    sc.T_E_L = cfg.frames.T_E_L;
    sc.T_E_C = cfg.frames.T_E_C;
    sc.T_B_bin = PoseConfig::of(truth);
    sim::SimCell cell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
    cell.generate(seed);
    const io::SimScanResult scan = io::simulateScan(cell, cfg, rng);
    const perception::BinLocation loc = perception::locateBin(scan.cloud, cfg.bin);
    nlohmann::json jb = {{"seed", seed}, {"ok", loc.ok}};
    if (!loc.ok) {
      ++failed;
      jb["error"] = loc.reason;
      per_bin.push_back(jb);
      continue;
    }
    bin_trans.push_back((loc.T_B_bin.translation() - truth.translation()).norm() * 1e3);
    bin_rot.push_back(rad2deg(Eigen::AngleAxisd(loc.T_B_bin.linear().transpose() * truth.linear()).angle()));
    bin_size.push_back(std::max(std::abs(loc.inner_size_m[0] - cfg.bin.inner_size_m[0]), std::abs(loc.inner_size_m[1] - cfg.bin.inner_size_m[1])) * 1e3);
    jb["trans_err_mm"] = bin_trans.back();
    jb["rot_err_deg"] = bin_rot.back();
    jb["size_err_mm"] = bin_size.back();
    jb["moved_mm"] = loc.moved_m * 1e3;
    jb["moved_deg"] = loc.moved_deg;
    per_bin.push_back(jb);
  }
  // The camera: its true frame off the config's by the offsets, the config's focal length 1 %
  // off the lens's, a chessboard on the empty bin's floor.
  std::vector<double> cam_trans, cam_rot, cam_focal, cam_rms;
  std::vector<Eigen::Matrix<double, 6, 1>> cam_err, cam_sigma;  // as the laser's: rotation (rad) then translation (m)
  nlohmann::json per_cam = nlohmann::json::array();
  for (int r = 0; r < reps && (what == "all" || what == "camera"); ++r) {
    const uint64_t seed = seed0 + static_cast<uint64_t>(r);
    Rng rng(seed * 15485863 + 11);
    CellConfig cfg = base;
    Pose delta = Pose::Identity();
    delta.linear() = Eigen::AngleAxisd(deg2rad(offset_deg), randomUnit(rng)).toRotationMatrix();
    delta.translation() = randomUnit(rng) * offset_mm * 1e-3;
    const Pose truth = cfg.frames.T_E_C.pose() * delta;
    SimCommissioning& sc = cfg.sim.commissioning;
    sc.true_frames = true;
    sc.T_E_L = cfg.frames.T_E_L;
    sc.T_E_C = PoseConfig::of(truth);
    sc.T_B_bin = cfg.bin.T_B_bin;
    sc.true_intrinsics = true;
    sc.intrinsics = cfg.camera.intrinsics;
    sc.board = true;
    sc.robot_accuracy_m = repeatability_mm * 1e-3;
    cfg.perception.uncertainty.repeatability_m = repeatability_mm * 1e-3;
    const CameraIntrinsics k_true = cfg.camera.intrinsics.k;
    const double f = 1 + 0.01 * (rng.bernoulli(0.5) ? 1 : -1);
    cfg.camera.intrinsics.k.fx *= f;
    cfg.camera.intrinsics.k.fy *= f;
    SimRig rig(cfg);
    rig.start(seed);
    CellWait wait(rig.clock());
    const calib::CameraRun run = calib::calibrateCamera(rig.devices(), cfg, wait);
    rig.stop();
    wall_contacts += rig.counters().transit_collisions;
    nlohmann::json jc = {{"seed", seed}, {"ok", run.ok}};
    if (!run.ok) {
      ++failed;
      jc["error"] = run.error;
      per_cam.push_back(jc);
      std::fprintf(stderr, "bench-calibration: camera, seed %llu: %s\n", static_cast<unsigned long long>(seed), run.error.c_str());
      continue;
    }
    const calib::CameraCalibration& c = run.result;
    cam_trans.push_back((c.T_E_C.translation() - truth.translation()).norm() * 1e3);
    cam_rot.push_back(rad2deg(Eigen::AngleAxisd(c.T_E_C.linear().transpose() * truth.linear()).angle()));
    cam_focal.push_back(100 * std::max(std::abs(c.intrinsics.fx - k_true.fx), std::abs(c.intrinsics.fy - k_true.fy)) / k_true.fx);
    cam_rms.push_back(c.rms_px);
    Eigen::Matrix<double, 6, 1> e, sg;
    e.head<3>() = calib::logRotation(c.T_E_C.linear() * truth.linear().transpose());
    e.tail<3>() = c.T_E_C.translation() - truth.translation();
    sg.head<3>() = c.sigma_rotation_rad;
    sg.tail<3>() = c.sigma_translation_m;
    cam_err.push_back(e);
    cam_sigma.push_back(sg);

    jc["trans_err_mm"] = cam_trans.back();
    jc["rot_err_deg"] = cam_rot.back();
    jc["focal_err_pct"] = cam_focal.back();
    jc["reprojection_rms_px"] = c.rms_px;
    jc["sigma_translation_mm"] = {sg[3] * 1e3, sg[4] * 1e3, sg[5] * 1e3};
    jc["sigma_rotation_deg"] = {rad2deg(sg[0]), rad2deg(sg[1]), rad2deg(sg[2])};
    jc["err_translation_mm"] = {e[3] * 1e3, e[4] * 1e3, e[5] * 1e3};
    jc["err_rotation_deg"] = {rad2deg(e[0]), rad2deg(e[1]), rad2deg(e[2])};
    jc["images"] = run.views;
    jc["rejected"] = run.rejected;
    per_cam.push_back(jc);
    std::fprintf(stderr, "bench-calibration: camera, seed %llu: %.4f mm, %.4f deg, focal %.4f %%\n", static_cast<unsigned long long>(seed),
                 cam_trans.back(), cam_rot.back(), cam_focal.back());
  }
  double camera_ratio = 0;
  const nlohmann::json camera_agree = agreement(cam_err, cam_sigma, camera_ratio);

  auto worst = [](const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); };
  nlohmann::json j = {
      {"reps", reps},
      {"failed", failed},
      {"wall_contacts", wall_contacts},
      {"start_offset", {{"mm", offset_mm}, {"deg", offset_deg}, {"sphere_mm", sphere_offset_mm}}},
      {"robot_repeatability_mm", repeatability_mm},
      {"laser",
       {{"trans_err_mm", worst(trans_err)},
        {"rot_err_deg", worst(rot_err)},
        {"trans_err_mm_median", median(trans_err)},
        {"rot_err_deg_median", median(rot_err)},
        {"residual_rms_mm_median", median(rms)},
        {"duration_s_median", median(durations)}}},
      {"sigma_agreement", worst_ratio},
      {"sigma", agree},
      {"camera",
       {{"trans_err_mm", worst(cam_trans)},
        {"rot_err_deg", worst(cam_rot)},
        {"focal_err_pct", worst(cam_focal)},
        {"trans_err_mm_median", median(cam_trans)},
        {"rot_err_deg_median", median(cam_rot)},
        {"focal_err_pct_median", median(cam_focal)},
        {"reprojection_rms_px_median", median(cam_rms)},
        {"sigma_agreement", camera_ratio},
        {"sigma", camera_agree}}},
      {"per_camera", per_cam},
      {"bin",
       {{"trans_err_mm", worst(bin_trans)},
        {"rot_err_deg", worst(bin_rot)},
        {"inner_size_err_mm", worst(bin_size)},
        {"trans_err_mm_median", median(bin_trans)},
        {"rot_err_deg_median", median(bin_rot)}}},
      {"per_bin", per_bin},
      {"wall_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count()},
      {"per_rep", per_rep}};
  io::writeText(json_out, j.dump(1) + "\n");
  nlohmann::json brief = j;
  brief.erase("per_rep");
  brief.erase("per_bin");
  brief.erase("per_camera");
  std::cout << brief.dump(1) << std::endl;
  return failed == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::runMain("bench-calibration", [&] { return toolMain(argc, argv); });
}
