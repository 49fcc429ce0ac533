#include "calibration/bin_run.h"

#include <sstream>

#include "calibration/cell_motion.h"
#include "calibration/pose_text.h"
#include "controller/reachability.h"
#include "controller/scan_acquisition.h"
#include "controller/scan_plan.h"
#include "perception/scan_assembler.h"

namespace cell::calib {

BinRun locateBinOnCell(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop) {
  BinRun run;
  if (!waitReady(*dev.robot, wait, cfg.controller.robot_timeout_ms, run.error)) return run;
  const ScanSweep sweep = planSweep(cfg.bin, cfg.scan);
  Pose from;
  const rsi::Joints q = jointsAt(*dev.robot, from);
  if (const std::string why = pathProblem(*dev.robot, cfg, from, q, {sweep.start, sweep.end}); !why.empty()) {
    run.error = "the way to the scan sweep and the sweep: " + why + " (start the arm above the bin)";
    return run;
  }
  if (!dev.scanner || dev.scanner->open() != DriverStatus::Ok) {
    run.error = "cannot open the scanner" + (dev.scanner ? ": " + dev.scanner->lastError() : std::string());
    return run;
  }
  const int64_t t0 = wait.nowNs();
  if (!moveTo(*dev.robot, wait, {sweep.start}, 0.0, cfg.controller.motion_timeout_s, stop, run.error)) return run;
  std::vector<Profile> profiles;
  SweepLimits lim;
  lim.rate_hz = cfg.scanner.rate_hz;
  lim.grab_timeout_ms = std::max(20, cfg.scanner.timeout_ms);
  lim.timeout_s = cfg.controller.motion_timeout_s;
  const SweepRecord rec = recordSweep(*dev.robot, *dev.scanner, wait, {sweep.end, cfg.scan.speed_mps, sweep.duration_s}, lim, stop, profiles);
  if (rec.end != SweepEnd::Complete) {
    run.error = "the sweep: " + rec.reason;
    return run;
  }
  if (const std::string bad = judgeSweep(rec, cfg.scanner.rate_hz); !bad.empty()) {
    run.error = "the sweep is not usable: " + bad;
    return run;
  }
  std::vector<perception::ProfileView> views;
  for (std::size_t i = 0; i < rec.profiles; ++i) {
    const Profile& p = profiles[i];
    views.push_back({p.stamp_ns, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
  }
  perception::OrganizedCloud cloud;
  perception::ScanAssembler(cfg.frames.T_E_L.pose()).assemble(views, rec.poses, cloud);
  run.location = perception::locateBin(cloud, cfg.bin);
  run.duration_ns = wait.nowNs() - t0;
  if (!run.location.ok) {
    run.error = "the bin is not located: " + run.location.reason;
    return run;
  }
  run.ok = true;
  return run;
}

nlohmann::json BinRun::report() const {
  nlohmann::json j;
  j["ok"] = ok;
  if (!ok) j["error"] = error;
  j["duration_s"] = static_cast<double>(duration_ns) * 1e-9;
  if (location.ok) {
    j["T_B_bin"] = poseJson(location.T_B_bin);
    j["inner_size_m"] = location.inner_size_m;
    j["moved_mm"] = location.moved_m * 1e3;
    j["moved_deg"] = location.moved_deg;
    j["floor_points"] = location.floor_points;
    j["wall_points"] = location.wall_points;
    j["rim_points"] = location.rim_points;
    j["floor_rms_mm"] = location.floor_rms_m * 1e3;
    j["wall_rms_mm"] = location.wall_rms_m * 1e3;
  }
  return j;
}

std::string binFragment(const BinRun& run, const std::string& provenance) {
  const perception::BinLocation& l = run.location;
  std::ostringstream y;
  y.precision(9);
  y << "# " << provenance << "\n"
    << "# " << l.moved_m * 1e3 << " mm and " << l.moved_deg << " deg from the config it was run with; " << l.floor_points
    << " floor, " << l.wall_points << " wall and " << l.rim_points << " rim points\n"
    << "bin:\n"
    << "  T_B_bin: " << poseYaml(l.T_B_bin) << "\n"
    << "  inner_size_m: [" << l.inner_size_m[0] << ", " << l.inner_size_m[1] << "]\n";
  return y.str();
}

}  // namespace cell::calib
