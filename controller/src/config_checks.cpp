#include "controller/config_checks.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "common/cli.h"
#include "controller/scan_plan.h"
#include "kuka_rsi/kinematics.h"

namespace cell {
namespace {

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

void address(const std::string& key, const std::string& value, bool allow_any) {
  if (allow_any && value == "0.0.0.0") return;
  if (!cli::isIpv4(value))
    throw ConfigError(key + ": '" + value + "' is not a numeric IPv4 address (the cell resolves no host names)");
}

std::string xyz(const Pose& p) {
  const Eigen::Vector3d t = p.translation();
  return "[" + num(t.x()) + ", " + num(t.y()) + ", " + num(t.z()) + "] m";
}

/// A fixed flange pose must be inside the workspace box and have an IK solution.
void reachable(const CellConfig& cfg, const rsi::Kinematics& k, const std::string& key, const Pose& T_B_E) {
  const Eigen::Vector3d t = T_B_E.translation();
  for (int i = 0; i < 3; ++i) {
    const std::size_t u = static_cast<std::size_t>(i);
    if (t[i] < cfg.rsi.workspace_min_m[u] - 1e-9 || t[i] > cfg.rsi.workspace_max_m[u] + 1e-9)
      throw ConfigError(key + ": the flange at " + xyz(T_B_E) + " is outside rsi.workspace_min_m/workspace_max_m");
  }
  rsi::Joints q{};
  const rsi::IkStatus st = k.inverse(T_B_E, cfg.rsi.kinematics.reference_deg, q);
  if (st != rsi::IkStatus::Ok)
    throw ConfigError(key + ": the flange at " + xyz(T_B_E) + " cannot be reached by the arm (" + rsi::toString(st) +
                      "; rsi.kinematics describes the arm)");
}

}  // namespace

void checkPlausible(const CellConfig& cfg) {
  // The robot link.
  const RsiConfig& r = cfg.rsi;
  if (r.cycle_ms != 4.0 && r.cycle_ms != 12.0)
    throw ConfigError("rsi.cycle_ms: " + num(r.cycle_ms) + " is not a cycle RSI runs: 4 (#IPO_FAST) or 12 (#IPO)");
  address("rsi.listen_address", r.listen_address, true);
  address("rsi.robot_address", r.robot_address, false);
  if (r.link_timeout_ms < 3 * r.cycle_ms)
    throw ConfigError("rsi.link_timeout_ms: " + std::to_string(r.link_timeout_ms) + " ms is under three cycles (" +
                      num(3 * r.cycle_ms) + " ms): one late packet would count as a lost link");
  if (r.busy_poll_us * 2 >= r.cycle_ms * 1000.0)
    throw ConfigError("rsi.busy_poll_us: " + std::to_string(r.busy_poll_us) + " us each side of the packet spans the whole " +
                      num(r.cycle_ms) + " ms cycle");
  // The sensors on the cell network.
  if (cfg.camera.backend != CameraBackend::Sim && !cfg.camera.address.empty()) address("camera.address", cfg.camera.address, false);
  if (cfg.scanner.backend != ScannerBackend::Sim && !cfg.scanner.address.empty())
    address("scanner.address", cfg.scanner.address, false);

  // The fixed poses and the bin: reachable, inside the workspace.
  const rsi::Kinematics k(r.kinematics);
  const BinGeometry& bin = cfg.bin;
  const Eigen::Vector3d o = bin.T_B_bin.pose().translation();
  const double reach = std::hypot(o.x(), o.y());
  if (reach > 3.0)
    throw ConfigError("bin.T_B_bin: the bin's centre is " + num(reach) + " m from the robot's base axis (check the units: metres)");
  reachable(cfg, k, "camera.view_pose", cfg.camera.view_pose.pose());
  reachable(cfg, k, "controller.place_pose", cfg.controller.place_pose.pose());
  if (cfg.camera.backend == CameraBackend::Sim) {
    const auto& h = cfg.sim_robot.home_xyzabc;
    reachable(cfg, k, "sim_robot.home_xyzabc", poseFromXyzAbc({h[0] * 1e-3, h[1] * 1e-3, h[2] * 1e-3}, {h[3], h[4], h[5]}));
    if (cfg.sim_robot.cycle_ms != 4.0 && cfg.sim_robot.cycle_ms != 12.0)
      throw ConfigError("sim_robot.cycle_ms: " + num(cfg.sim_robot.cycle_ms) + " is not 4 or 12");
  }
  for (const bool comp : {false, true}) {
    const ScanSweep sw = planSweep(bin, cfg.scan, comp);
    const std::string what = std::string("the ") + (comp ? "complementary " : "") + "scan sweep over the bin (bin.T_B_bin, scan.*)";
    reachable(cfg, k, what + " at its start", sw.start);
    reachable(cfg, k, what + " at its end", sw.end);
  }
}

}  // namespace cell
