// cell-calibrate: commissioning on the cell (simulated or real, as the config's backends say).
//   laser   the laser scanner's hand-eye calibration T_E_L from sweeps over the calibration
//           sphere; writes a config fragment (--out) to pass as --overlay or to paste.
//   camera  the camera's intrinsics and T_E_C from images of a chessboard (calibration.camera);
//           writes a config fragment (--out).
//   bin     the bin's pose and inner size from one scan of it (floor, walls, rims); writes a
//           config fragment (--out).
//   verify  one short sphere scan with the config's T_E_L: how far the sphere's centre seen
//           from three sides lies from where the calibration measured it (exit 3 beyond
//           --tolerance-mm).
// The simulated cell places the sphere (sim.commissioning) itself.
#include <spdlog/spdlog.h>

#include <atomic>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "calibration/bin_run.h"
#include "calibration/camera_run.h"
#include "calibration/laser_run.h"
#include "common/cli.h"
#include "controller/cell_rig.h"
#include "controller/config_loader.h"
#include "controller/daemon.h"
#include "io/output_path.h"

using namespace cell;

namespace {

int toolMain(int argc, char** argv) {
  cli::Command cmd("cell-calibrate", "Commissioning: the laser scanner's hand-eye calibration on the sphere (laser), the bin located from its scan (bin), "
                   "the laser's check (verify).");
  cmd.withConfig(cli::Need::Required);
  std::string what, out, json_out;
  double tolerance_mm = 0.3;
  std::uint64_t seed = 1;
  cmd.positional("WHAT", what, "laser | camera | bin | verify", cli::PathKind::Any);
  cmd.path("--out", out, "laser, camera, bin: write the config fragment (YAML) here", cli::PathKind::Output);
  cmd.path("--json", json_out, "write the report (JSON) here", cli::PathKind::Output);
  cmd.option("--tolerance-mm", tolerance_mm, "verify: the largest drift that passes", {0.01, 100});
  cmd.option("--seed", seed, "the simulated cell's seed", {0, 9.2e18, false});
  cmd.parse(argc, argv);
  if (what != "laser" && what != "camera" && what != "bin" && what != "verify")
    cmd.fail("unknown WHAT '" + what + "' (laser, camera, bin, verify)");
  if (what != "verify" && out.empty()) cmd.fail(what + " needs --out FRAGMENT.yaml");
  CommonArgs common = cmd.common();
  CellConfig cfg = loadConfigOrExit(common, "cell-calibrate");
  if (cfg.camera.backend == CameraBackend::Sim && what == "camera" && !cfg.sim.commissioning.board) {
    cfg.sim.commissioning.board = true;
    spdlog::info("cell-calibrate: the simulated cell gets its chessboard (sim.commissioning)");
  }
  if (cfg.camera.backend == CameraBackend::Sim && (what == "laser" || what == "verify") && !cfg.sim.commissioning.sphere) {
    cfg.sim.commissioning.sphere = true;
    spdlog::info("cell-calibrate: the simulated cell gets its calibration sphere (sim.commissioning)");
  }
  std::unique_ptr<CellRig> rig = makeRig(cfg);
  rig->start(seed);
  spdlog::info("cell-calibrate: {}", rig->describe());
  std::atomic<bool> stop{false};
  std::atomic<int> signal_seen{0};
  installStopSignals(stop, signal_seen);
  CellWait wait(rig->clock());
  const CellDevices dev = rig->devices();
  auto finish = [&] {
    if (dev.robot && dev.robot->state().link_up) {
      dev.robot->requestStop();
      for (int i = 0; i < 500 && dev.robot->state().link_up; ++i) wait.sleepMs(4);
    }
    rig->stop();
  };
  if (what == "camera") {
    const calib::CameraRun c = calib::calibrateCamera(dev, cfg, wait, &stop);
    finish();
    nlohmann::json report = c.report();
    report["what"] = what;
    if (!json_out.empty()) io::writeText(json_out, report.dump(1) + "\n");
    std::cout << report.dump(1) << std::endl;
    if (!c.ok) {
      std::fprintf(stderr, "cell-calibrate: %s\n", c.error.c_str());
      return 1;
    }
    io::writeText(out, calib::cameraFragment(c, "cell-calibrate camera: intrinsics (calibrateCamera) and T_E_C (hand-eye, refined on the reprojection)"));
    std::fprintf(stderr, "cell-calibrate: wrote %s (use it with --overlay %s, or paste it into the config)\n", out.c_str(), out.c_str());
    return 0;
  }
  if (what == "bin") {
    const calib::BinRun b = calib::locateBinOnCell(dev, cfg, wait, &stop);
    finish();
    nlohmann::json report = b.report();
    report["what"] = what;
    if (!json_out.empty()) io::writeText(json_out, report.dump(1) + "\n");
    std::cout << report.dump(1) << std::endl;
    if (!b.ok) {
      std::fprintf(stderr, "cell-calibrate: %s\n", b.error.c_str());
      return 1;
    }
    io::writeText(out, calib::binFragment(b, "cell-calibrate bin: the bin's pose and inner size from its scan"));
    std::fprintf(stderr, "cell-calibrate: wrote %s (use it with --overlay %s, or paste it into the config)\n", out.c_str(), out.c_str());
    return 0;
  }
  calib::LaserRun run = what == "laser" ? calib::calibrateLaser(dev, cfg, wait, &stop) : calib::verifyLaser(dev, cfg, wait, &stop);
  finish();
  nlohmann::json report = run.report();
  report["what"] = what;
  if (what == "verify" && run.ok) {
    report["tolerance_mm"] = tolerance_mm;
    report["passed"] = run.drift_m * 1e3 <= tolerance_mm;
  }
  if (!json_out.empty()) io::writeText(json_out, report.dump(1) + "\n");
  std::cout << report.dump(1) << std::endl;
  if (!run.ok) {
    std::fprintf(stderr, "cell-calibrate: %s\n", run.error.c_str());
    return 1;
  }
  if (what == "laser") {
    io::writeText(out, calib::laserFragment(run, cfg, "cell-calibrate laser: T_E_L and the sphere's centre, solved together"));
    std::fprintf(stderr, "cell-calibrate: wrote %s (use it with --overlay %s, or paste it into the config)\n", out.c_str(),
                 out.c_str());
    return 0;
  }
  if (run.drift_m * 1e3 > tolerance_mm) {
    std::fprintf(stderr, "cell-calibrate: the laser calibration has drifted by %.3f mm (tolerance %.3f mm): run cell-calibrate laser\n",
                 run.drift_m * 1e3, tolerance_mm);
    return 3;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cli::runMain("cell-calibrate", [&] { return toolMain(argc, argv); });
}
