#include "calibration/laser_run.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "controller/reachability.h"
#include "controller/scan_acquisition.h"
#include "controller/transit.h"
#include "calibration/cell_motion.h"
#include "calibration/pose_text.h"

namespace cell::calib {

namespace {

Eigen::Vector3d vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

Pose homePose(const Eigen::Vector3d& c, double height) {
  return poseFromXyzAbc(c + Eigen::Vector3d(0, 0, height), {0, 0, 180});
}

/// The views of `plan` that the arm can make on the way home -> start -> end -> home.
std::vector<SphereView> reachableViews(const Robot& robot, const CellConfig& cfg, const Pose& home, const rsi::Joints& q_home,
                                       const std::vector<SphereView>& plan, std::vector<std::string>& skipped) {
  std::vector<SphereView> out;
  for (const SphereView& v : plan) {
    const std::string why = pathProblem(robot, cfg, home, q_home, {v.start, v.end, home});
    if (why.empty()) {
      out.push_back(v);
    } else {
      char buf[300];
      std::snprintf(buf, sizeof buf, "tilt %.0f deg, azimuth %.0f deg, spin %.0f deg: %s", v.tilt_deg, v.azimuth_deg,
                    v.spin_deg, why.c_str());
      skipped.emplace_back(buf);
    }
  }
  return out;
}

/// Sweep each view from home and back; the sphere's candidate points of each sweep.
bool sweepViews(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::vector<SphereView>& views,
                const Pose& home, const std::atomic<bool>* stop, std::vector<std::vector<SphereObservation>>& per_sweep,
                std::string& error) {
  const LaserCalibrationConfig& lc = cfg.calibration.laser;
  const int timeout_s = cfg.controller.motion_timeout_s;
  std::vector<Profile> profiles;
  SweepLimits lim;
  lim.rate_hz = cfg.scanner.rate_hz;
  lim.grab_timeout_ms = std::max(20, cfg.scanner.timeout_ms);
  lim.timeout_s = timeout_s;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const SphereView& v = views[k];
    if (!moveTo(*dev.robot, wait, {v.start}, lc.move_speed_mps, timeout_s, stop, error)) return false;
    SweepPlanned sp;
    sp.end = v.end;
    sp.peak_speed_mps = lc.sweep_speed_mps;
    sp.duration_s = (v.end.translation() - v.start.translation()).norm() / lc.sweep_speed_mps + 1.0;
    const SweepRecord r = recordSweep(*dev.robot, *dev.scanner, wait, sp, lim, stop, profiles);
    if (r.end != SweepEnd::Complete) {
      error = "sweep " + std::to_string(k + 1) + ": " + r.reason;
      return false;
    }
    if (const std::string bad = judgeSweep(r, cfg.scanner.rate_hz); !bad.empty()) {
      error = "sweep " + std::to_string(k + 1) + " is not usable: " + bad;
      return false;
    }
    std::vector<SphereObservation> obs;
    for (std::size_t i = 0; i < r.profiles; ++i) {
      const Profile& p = profiles[i];
      const auto pose = poseAt(r.poses, p.stamp_ns, 2'000'000);
      if (!pose) continue;
      for (std::size_t j = 0; j < p.size(); ++j)
        if (p.valid[j]) obs.push_back({*pose, Eigen::Vector3d(p.x_m[j], 0.0, p.z_m[j]), static_cast<int>(k)});
    }
    per_sweep.push_back(std::move(obs));
    if (!moveTo(*dev.robot, wait, {home}, lc.move_speed_mps, timeout_s, stop, error)) return false;
  }
  return true;
}

/// The sphere's points of each sweep, found with the T_E_L given (the nominal one: a sweep
/// with a wrong calibration still shows the sphere, only sheared, hence the wide band).
std::vector<SphereObservation> spherePoints(const std::vector<std::vector<SphereObservation>>& per_sweep, const Pose& T_E_L,
                                            const Eigen::Vector3d& c, double radius, std::vector<Eigen::Vector3d>& centres) {
  std::vector<SphereObservation> all;
  centres.clear();
  for (const auto& obs : per_sweep) {
    Eigen::Vector3d ck = c;
    const std::vector<std::size_t> in = sphereInliers(obs, T_E_L, c, radius, radius + 0.04, 0.002, &ck);
    if (in.empty()) continue;
    centres.push_back(ck);
    for (std::size_t i : in) all.push_back(obs[i]);
  }
  return all;
}

ViewPlanOptions planOptions(const CellConfig& cfg) {
  const LaserCalibrationConfig& lc = cfg.calibration.laser;
  ViewPlanOptions o;
  o.standoff_m = lc.standoff_m;
  o.max_tilt_deg = lc.max_tilt_deg;
  o.azimuths = lc.azimuths;
  o.sweep_half_m = cfg.calibration.sphere.radius_m + lc.sweep_margin_m;
  // Well inside the fan at the nearest stand-off.
  o.line_offset_m = lc.line_offset * (1 - o.standoff_spread) * lc.standoff_m * std::tan(deg2rad(cfg.scanner.fan_angle_deg / 2));
  return o;
}

LineGeometry lineOf(const ScannerConfig& s) {
  LineGeometry g;
  g.points = s.points_per_profile;
  g.fan_angle_deg = s.fan_angle_deg;
  g.z_min_m = s.z_min_m;
  g.z_max_m = s.z_max_m;
  return g;
}

}  // namespace

LaserRun calibrateLaser(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop) {
  LaserRun run;
  const Eigen::Vector3d c0 = vec(cfg.calibration.sphere.centre_m);
  const double radius = cfg.calibration.sphere.radius_m;
  const Pose T_E_L0 = cfg.frames.T_E_L.pose();
  if (!waitReady(*dev.robot, wait, cfg.controller.robot_timeout_ms, run.error)) return run;
  const Pose home = homePose(c0, cfg.calibration.laser.home_height_m);
  rsi::Joints q_home{};
  if (!reachHome(*dev.robot, cfg, home, "the pose above the sphere (calibration.sphere.centre_m + home_height_m)", q_home, run.error))
    return run;
  run.views = reachableViews(*dev.robot, cfg, home, q_home, planSphereViews(c0, T_E_L0, planOptions(cfg)), run.skipped);
  // Before anything moves: would these views determine the answer?
  const auto predicted = predictSphereObservations(run.views, T_E_L0, c0, radius, lineOf(cfg.scanner), 15, 16);
  const Conditioning cond = sphereConditioning(predicted, T_E_L0, c0);
  run.predicted_condition = cond.condition;
  if (run.views.size() < 3 || !(cond.condition <= cfg.calibration.laser.max_condition)) {
    char buf[300];
    std::snprintf(buf, sizeof buf,
                  "the %zu reachable views would not determine the laser's frame (condition %.3g, limit %.3g, weakest: %s); "
                  "move the sphere where the arm can look at it from more sides, or raise calibration.laser.max_tilt_deg",
                  run.views.size(), cond.condition, cfg.calibration.laser.max_condition, cond.weakest.c_str());
    run.error = buf;
    return run;
  }
  if (!dev.scanner || dev.scanner->open() != DriverStatus::Ok) {
    run.error = "cannot open the scanner" + (dev.scanner ? ": " + dev.scanner->lastError() : std::string());
    return run;
  }
  const int64_t t0 = wait.nowNs();
  if (!moveTo(*dev.robot, wait, {home}, cfg.calibration.laser.move_speed_mps, cfg.controller.motion_timeout_s, stop, run.error))
    return run;
  std::vector<std::vector<SphereObservation>> per_sweep;
  if (!sweepViews(dev, cfg, wait, run.views, home, stop, per_sweep, run.error)) return run;
  const std::vector<SphereObservation> obs = spherePoints(per_sweep, T_E_L0, c0, radius, run.sweep_centres);
  if (run.sweep_centres.size() < 3) {
    run.error = "the sphere was found in " + std::to_string(run.sweep_centres.size()) + " of " + std::to_string(per_sweep.size()) +
                " sweeps (need 3): check calibration.sphere.centre_m and radius_m";
    return run;
  }
  Eigen::Vector3d c_start = Eigen::Vector3d::Zero();
  for (const auto& c : run.sweep_centres) c_start += c;
  c_start /= static_cast<double>(run.sweep_centres.size());
  SolveOptions so;
  so.radius_m = radius;
  so.reject_sigmas = cfg.calibration.laser.reject_sigmas;
  so.repeatability_m = cfg.perception.uncertainty.repeatability_m;
  so.max_condition = cfg.calibration.laser.max_condition;
  run.result = solveLaserSphere(obs, T_E_L0, c_start, so);
  run.duration_ns = wait.nowNs() - t0;
  if (!run.result.ok) {
    run.error = run.result.reason;
    return run;
  }
  run.ok = true;
  return run;
}

LaserRun verifyLaser(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop) {
  LaserRun run;
  const Eigen::Vector3d c0 = vec(cfg.calibration.sphere.centre_m);
  const double radius = cfg.calibration.sphere.radius_m;
  const Pose T_E_L = cfg.frames.T_E_L.pose();
  if (!waitReady(*dev.robot, wait, cfg.controller.robot_timeout_ms, run.error)) return run;
  const Pose home = homePose(c0, cfg.calibration.laser.home_height_m);
  rsi::Joints q_home{};
  if (!reachHome(*dev.robot, cfg, home, "the pose above the sphere (calibration.sphere.centre_m + home_height_m)", q_home, run.error))
    return run;
  // Straight down, then the outer ring's views on opposite sides: a wrong rotation moves
  // their centres apart, a wrong translation or a moved sphere moves them together.
  std::vector<SphereView> plan = planSphereViews(c0, T_E_L, planOptions(cfg));
  std::vector<SphereView> pick;
  for (const SphereView& v : plan) {
    const bool down = v.tilt_deg == 0 && v.spin_deg == 0;
    const bool outer = v.tilt_deg == cfg.calibration.laser.max_tilt_deg && v.spin_deg == 0;
    if (down || outer) pick.push_back(v);
  }
  run.views = reachableViews(*dev.robot, cfg, home, q_home, pick, run.skipped);
  if (run.views.size() > 3) run.views.resize(3);
  if (run.views.empty()) {
    run.error = "no view of the sphere is in reach";
    return run;
  }
  if (!dev.scanner || dev.scanner->open() != DriverStatus::Ok) {
    run.error = "cannot open the scanner" + (dev.scanner ? ": " + dev.scanner->lastError() : std::string());
    return run;
  }
  const int64_t t0 = wait.nowNs();
  if (!moveTo(*dev.robot, wait, {home}, cfg.calibration.laser.move_speed_mps, cfg.controller.motion_timeout_s, stop, run.error))
    return run;
  std::vector<std::vector<SphereObservation>> per_sweep;
  if (!sweepViews(dev, cfg, wait, run.views, home, stop, per_sweep, run.error)) return run;
  spherePoints(per_sweep, T_E_L, c0, radius, run.sweep_centres);
  run.duration_ns = wait.nowNs() - t0;
  if (run.sweep_centres.size() < per_sweep.size()) {
    run.error = "the sphere was not found in every sweep (" + std::to_string(run.sweep_centres.size()) + " of " +
                std::to_string(per_sweep.size()) + ")";
    return run;
  }
  for (const auto& c : run.sweep_centres) run.drift_m = std::max(run.drift_m, (c - c0).norm());
  run.ok = true;
  return run;
}

nlohmann::json LaserRun::report() const {
  nlohmann::json j;
  j["ok"] = ok;
  if (!ok) j["error"] = error;
  j["views"] = views.size();
  j["skipped_views"] = skipped;
  j["predicted_condition"] = predicted_condition;
  j["duration_s"] = static_cast<double>(duration_ns) * 1e-9;
  if (result.ok) {
    const Eigen::Vector3d st = result.sigmaTranslationM(), sr = result.sigmaRotationRad();
    j["T_E_L"] = poseJson(result.T_E_L);
    j["sigma_translation_mm"] = {st.x() * 1e3, st.y() * 1e3, st.z() * 1e3};
    j["sigma_rotation_deg"] = {rad2deg(sr.x()), rad2deg(sr.y()), rad2deg(sr.z())};
    j["sphere_centre_m"] = {result.centre_B.x(), result.centre_B.y(), result.centre_B.z()};
    j["residual_rms_mm"] = result.rms_m * 1e3;
    j["points"] = result.points;
    j["inliers"] = result.inliers;
    j["sweeps"] = result.sweeps;
    j["condition"] = result.condition;
  }
  if (!sweep_centres.empty()) {
    nlohmann::json cs = nlohmann::json::array();
    for (const auto& c : sweep_centres) cs.push_back({c.x(), c.y(), c.z()});
    j["sweep_centres_m"] = cs;
    j["drift_mm"] = drift_m * 1e3;
  }
  return j;
}

std::string laserFragment(const LaserRun& run, const CellConfig& cfg, const std::string& provenance) {
  const LaserCalibration& r = run.result;
  const Eigen::Vector3d st = r.sigmaTranslationM(), sr = r.sigmaRotationRad();
  // The uncertainty model takes one sigma for the translation and one for the rotation: the
  // largest, with the robot's and the sphere's own share already in it.
  const double s_t = std::max(st.maxCoeff(), 1e-6);
  const double s_r = std::max(rad2deg(sr.maxCoeff()), 1e-5);
  std::ostringstream y;
  y.precision(9);
  y << "# " << provenance << "\n"
    << "# residual " << r.rms_m * 1e3 << " mm RMS over " << r.inliers << " of " << r.points << " points in " << r.sweeps
    << " sweeps; condition " << r.condition << "\n"
    << "# 1-sigma: translation " << st.x() * 1e3 << " " << st.y() * 1e3 << " " << st.z() * 1e3 << " mm, rotation "
    << rad2deg(sr.x()) << " " << rad2deg(sr.y()) << " " << rad2deg(sr.z()) << " deg (about E x, y, z)\n"
    << "frames:\n"
    << "  T_E_L: " << poseYaml(r.T_E_L) << "\n"
    << "perception:\n"
    << "  uncertainty:\n"
    << "    scanner_translation_sigma_m: " << s_t << "\n"
    << "    scanner_rotation_sigma_deg: " << s_r << "\n"
    << "calibration:\n"
    << "  sphere:\n"
    << "    radius_m: " << cfg.calibration.sphere.radius_m << "\n"
    << "    centre_m: [" << r.centre_B.x() << ", " << r.centre_B.y() << ", " << r.centre_B.z()
    << "]   # as measured: cell-calibrate verify compares with it\n";
  return y.str();
}

}  // namespace cell::calib
