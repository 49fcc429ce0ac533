#pragma once
// cell-calibrate's laser procedure on a running cell (simulated or real): plan the views over
// the sphere within reach, refuse a pose set that would not determine the answer before the
// arm moves, sweep each view, pick out the sphere's points and solve. Also the short check of a
// calibration already in the config (verify), and the YAML fragment that carries the result.
#include <atomic>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "calibration/laser_calibration.h"
#include "controller/cell_config.h"
#include "controller/cell_wait.h"
#include "controller/devices.h"

namespace cell::calib {

struct LaserRun {
  bool ok = false;
  std::string error;                ///< why it stopped, for a person (empty when ok)
  LaserCalibration result;
  std::vector<SphereView> views;    ///< the views swept
  std::vector<std::string> skipped; ///< views left out, each with its reason
  double predicted_condition = 0;   ///< of the planned views, before moving
  int64_t duration_ns = 0;          ///< cell clock, first motion to the solution
  /// For verify: each sweep's sphere centre (the config's T_E_L) and the largest distance of
  /// one from the configured centre.
  std::vector<Eigen::Vector3d> sweep_centres;
  double drift_m = 0;
  nlohmann::json report() const;
};

/// The full calibration: every reachable view, all points, T_E_L and the sphere's centre.
LaserRun calibrateLaser(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop = nullptr);

/// The check: three views with the config's T_E_L; each sweep's sphere centre against the
/// config's (calibration.sphere.centre_m, as the calibration measured it). drift_m is the
/// largest difference.
LaserRun verifyLaser(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop = nullptr);

/// The config fragment (an --overlay) with the result and its uncertainty.
std::string laserFragment(const LaserRun& run, const CellConfig& cfg, const std::string& provenance);

}  // namespace cell::calib
