// bench-uncertainty: the pose uncertainty model against simulated scans. A lying pellet is
// scanned with the simulated laser scanner many times; each scan draws a fresh scanner-to-
// flange calibration error and robot repeatability offset from the configured priors (and
// the scanner's own range noise). The analytic covariance of each estimate is compared with
// the empirical covariance of the repeated estimates, the ellipsoids' coverage of the true
// centroids is counted, and failed first picks (the calibration error pushing the cup off a
// tight grasp tolerance) are retried with and without the correction grid.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <map>
#include <random>

#include "common/rng.h"
#include "controller/config_loader.h"
#include "drivers/sim/grasp.h"
#include "drivers/sim/sim_sensors.h"
#include "drivers/sim/world.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "perception/patch.h"
#include "perception/pipeline.h"
#include "perception/scan_assembler.h"
#include "perception/uncertainty.h"

using namespace cell;
using perception::UncertaintyConfig;

namespace {

struct Scene {
  sim::World world;
  Eigen::Vector3d truth;  // surface centroid
};

struct Estimate {
  bool ok = false;
  Eigen::Vector3d c, n, axis;
  Eigen::Matrix3d cov, ncov;
};

Eigen::Vector3d gauss3(std::mt19937_64& g, double s) {
  std::normal_distribution<double> nd(0, s);
  return {nd(g), nd(g), nd(g)};
}

}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-uncertainty", "Checks the pose uncertainty model against repeated simulated scans, as JSON.");
  cmd.withConfig();
  std::uint64_t seed = 1;
  int objects = 8, scans = 100;
  double tol_mm = 0.5;
  std::string json_out;
  cmd.option("--seed", seed, "seed", {0, 9.2e18});
  cmd.option("--objects", objects, "objects per bin", {1, 200});
  cmd.option("--scans", scans, "repeated scans", {2, 100000});
  cmd.option("--tol-mm", tol_mm, "tolerance [mm]", {0.001, 100});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  const double tol_m = tol_mm * 1e-3;
  auto common = cmd.common();

  CellConfig cfg = loadConfigOrExit(common, "bench-uncertainty");
  // A narrow fan over the object keeps each scan small: 320 points over ~10 cm.
  ScannerConfig sc = cfg.scanner;
  sc.points_per_profile = 320;
  sc.fan_angle_deg = 8;
  SimConfig simc = cfg.sim;
  simc.outlier_fraction = 0;
  UncertaintyConfig& uc = cfg.perception.uncertainty;
  simc.range_noise_m = uc.range_sigma_m;
  const double height = 0.85, spacing = 0.0005, half_sweep = 0.07;
  uc.profile_spacing_m = spacing;
  uc.point_pitch_m = 2 * (height - 0.1) * std::tan(deg2rad(sc.fan_angle_deg / 2)) / sc.points_per_profile;
  const sim::SimScannerModel scanner(sc, simc);
  const Pose T_E_L = cfg.frames.T_E_L.pose();
  const Pose T_B_bin = cfg.bin.T_B_bin.pose();
  const double chi2 = perception::chiSquare3Quantile(uc.level);
  std::mt19937_64 g(seed);             // scenes and scan errors
  std::mt19937_64 pick_rng(seed + 2);  // pick-time repeatability: retries do not shift the scans
  Rng render_rng(seed + 1);

  std::vector<double> rel_diffs;
  int inside = 0, total = 0, failed_first = 0, rec_grid = 0, rec_plain = 0, lost = 0;
  std::vector<int> grid_attempts;
  std::map<std::string, int> first_reasons;
  nlohmann::json per_object = nlohmann::json::array();
  for (int o = 0; o < objects; ++o) {
    // A lying pellet near the sweep line, random yaw.
    std::uniform_real_distribution<double> U(-1, 1);
    const double r = 0.010 + 0.004 * (0.5 + 0.5 * U(g)), len = 0.04 + 0.02 * (0.5 + 0.5 * U(g));
    const Eigen::Vector3d centre = T_B_bin * Eigen::Vector3d(0.02 * U(g), 0.02 * U(g), r);
    const double yaw = kPi * U(g);
    sim::World world(cfg.bin, cfg.sim.floor_albedo, cfg.sim.wall_albedo);
    sim::SimObject obj = sim::SimObject::cylinder(0, sim::ObjectKind::Pellet, sim::Material::DarkMatte, r, len);
    obj.T_B_O = Pose::Identity();
    obj.T_B_O.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY())).toRotationMatrix();
    obj.T_B_O.translation() = centre;
    world.objects().push_back(obj);
    const Eigen::Vector3d truth = centre + r * Eigen::Vector3d::UnitZ();
    // The sweep: flange down, along B y over the object.
    const Eigen::Vector3d dir(0, 1, 0);
    Pose start = poseFromXyzAbc({T_B_bin.translation().x(), centre.y() - half_sweep, T_B_bin.translation().z() + height}, {0, 0, 180});
    perception::ScanGeometry geo;
    geo.T_B_E_start = start;
    geo.direction = dir;
    geo.T_E_L = T_E_L;
    const int profiles = static_cast<int>(2 * half_sweep / spacing);
    std::vector<Eigen::Vector3d> est_c, est_n;
    std::vector<Estimate> ests;
    for (int k = 0; k < scans; ++k) {
      // This scan's errors: calibration (in E, about the flange) and repeatability.
      const Eigen::Vector3d dt = gauss3(g, uc.scanner_translation_sigma_m);
      const Eigen::Vector3d dth = gauss3(g, deg2rad(uc.scanner_rotation_sigma_deg));
      const Eigen::Vector3d rep = gauss3(g, uc.repeatability_m);
      Pose delta = Pose::Identity();
      delta.linear() = (dth.norm() > 0 ? Eigen::AngleAxisd(dth.norm(), dth.normalized()) : Eigen::AngleAxisd(0, Eigen::Vector3d::UnitX())).toRotationMatrix();
      delta.translation() = dt;
      const Pose T_E_L_true = delta * T_E_L;
      std::vector<Profile> prof(static_cast<std::size_t>(profiles));
      std::vector<perception::ProfileView> views;
      std::vector<StampedPose> poses;
      for (int i = 0; i < profiles; ++i) {
        Pose commanded = start;
        commanded.translation() += dir * (spacing * i);
        Pose actual = commanded;
        actual.translation() += rep;
        const int64_t t = static_cast<int64_t>(i) * 1'000'000;
        scanner.render(world, actual * T_E_L_true, render_rng, prof[static_cast<std::size_t>(i)]);
        poses.push_back({t, commanded});
        const Profile& p = prof[static_cast<std::size_t>(i)];
        views.push_back({t, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
      }
      perception::OrganizedCloud cloud;
      perception::ScanAssembler(T_E_L).assemble(views, poses, cloud);
      perception::PerceptionInput in;
      in.cloud = &cloud;
      in.bin = &cfg.bin;
      in.viewpoint = (T_B_bin * Eigen::Vector3d(0, 0, 1)).cast<float>();
      in.scan = &geo;
      const auto out = perception::perceive(in, cfg.perception);
      Estimate e;
      double best = 0.02;
      for (const auto& d : out.detections) {
        if (d.kind != perception::DetectionKind::Cylinder || !d.has_uncertainty) continue;
        const double dist = (d.centroid - truth).norm();
        if (dist < best) {
          best = dist;
          e = {true, d.centroid, d.approach_normal, d.axis, d.centroid_cov, d.normal_cov};
        }
      }
      if (!e.ok) {
        ++lost;
        continue;
      }
      est_c.push_back(e.c);
      est_n.push_back(e.n);
      ests.push_back(e);
      // Coverage of the truth by this estimate's ellipsoid.
      const Eigen::Vector3d err = e.c - truth;
      const double m2 = err.dot(e.cov.ldlt().solve(err));
      ++total;
      inside += m2 <= chi2 ? 1 : 0;
      // The pick: the cup on the estimate, a tight position tolerance.
      SimConfig gc = simc;
      gc.grasp_position_tol_m = tol_m;
      sim::GripperGeometry gg{cfg.gripper.rod_radius_m, cfg.gripper.rod_length_m};
      auto pickAt = [&](const Eigen::Vector3d& p) {
        const Pose T = perception::approachPose(p + gauss3(pick_rng, uc.repeatability_m), e.n, e.axis);
        return sim::evaluateGrasp(world, T, gg, gc).result == sim::GraspResult::Ok;
      };
      {
        const Pose T0 = perception::approachPose(e.c, e.n, e.axis);
        const auto res = sim::evaluateGrasp(world, T0, gg, gc);
        if (res.result == sim::GraspResult::Ok) continue;
        ++first_reasons[sim::toString(res.result)];
      }
      ++failed_first;
      const auto ell = perception::confidenceEllipsoid(e.c, e.cov, uc.level);
      const auto grid = perception::correctionGrid(ell, e.cov, uc.grid_step_m, uc.grid_max_points);
      int attempts = 0;
      bool ok = false;
      for (const auto& off : grid) {
        ++attempts;
        if (pickAt(e.c + off)) {
          ok = true;
          break;
        }
      }
      if (ok) {
        ++rec_grid;
        grid_attempts.push_back(attempts);
      }
      // Without the grid: the same pose again, as many times.
      bool plain = false;
      for (std::size_t a = 0; a < std::max<std::size_t>(1, grid.size()) && !plain; ++a) plain = pickAt(e.c);
      rec_plain += plain ? 1 : 0;
    }
    if (ests.size() >= 10) {
      const auto emp = perception::sampleGaussian(est_c);
      const auto emp_n = perception::sampleGaussian(est_n);
      Eigen::Matrix3d an = Eigen::Matrix3d::Zero(), an_n = Eigen::Matrix3d::Zero();
      for (const auto& e : ests) {
        an += e.cov;
        an_n += e.ncov;
      }
      an /= static_cast<double>(ests.size());
      an_n /= static_cast<double>(ests.size());
      const double rel = (emp.cov - an).norm() / an.norm();
      rel_diffs.push_back(rel);
      per_object.push_back({{"radius_mm", r * 1e3},
                            {"scans", ests.size()},
                            {"empirical_sd_mm", {std::sqrt(emp.cov(0, 0)) * 1e3, std::sqrt(emp.cov(1, 1)) * 1e3, std::sqrt(emp.cov(2, 2)) * 1e3}},
                            {"analytic_sd_mm", {std::sqrt(an(0, 0)) * 1e3, std::sqrt(an(1, 1)) * 1e3, std::sqrt(an(2, 2)) * 1e3}},
                            {"bias_mm", (emp.mean - truth).norm() * 1e3},
                            {"normal_sd_deg", {{"empirical", rad2deg(std::sqrt(emp_n.cov.trace() / 2))}, {"analytic", rad2deg(std::sqrt(an_n.trace() / 2))}}},
                            {"rel_diff", rel}});
    }
    std::fprintf(stderr, "bench-uncertainty: object %d/%d done\n", o + 1, objects);
  }
  std::sort(rel_diffs.begin(), rel_diffs.end());
  std::sort(grid_attempts.begin(), grid_attempts.end());
  const double med = rel_diffs.empty() ? 1e9 : rel_diffs[rel_diffs.size() / 2];
  const nlohmann::json j = {{"seed", seed},
                            {"empirical_vs_analytic_rel_diff", med},
                            {"level", uc.level},
                            {"coverage", total ? static_cast<double>(inside) / total : 0.0},
                            {"recovery_with_grid", failed_first ? static_cast<double>(rec_grid) / failed_first : 0.0},
                            {"recovery_without_grid", failed_first ? static_cast<double>(rec_plain) / failed_first : 0.0},
                            {"estimates", total},
                            {"lost_scans", lost},
                            {"failed_first_picks", failed_first},
                            {"grid_attempts_median", grid_attempts.empty() ? 0 : grid_attempts[grid_attempts.size() / 2]},
                            {"grasp_tolerance_mm", tol_m * 1e3},
                            {"first_failure_reasons", first_reasons},
                            {"per_object", per_object}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-uncertainty", [&] { return toolMain(argc, argv); });
}
