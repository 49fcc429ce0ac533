#include "calibration/cell_motion.h"

#include "controller/reachability.h"
#include "controller/scan_acquisition.h"
#include "controller/transit.h"

namespace cell::calib {

/// Where the arm is told to be and its joints there (the IK branch nearest the reference).
rsi::Joints jointsAt(const Robot& robot, Pose& flange) {
  const RobotState s = robot.state();
  flange = s.commanded;
  const rsi::Kinematics& k = robot.kinematics();
  rsi::Joints q = k.config().reference_deg, out{};
  if (k.inverse(flange, q, out) == rsi::IkStatus::Ok) q = out;
  return q;
}

std::string wallProblem(const CellConfig& cfg, const Pose& from, const std::vector<Pose>& to) {
  const Pose T_E_T = cfg.frames.T_E_T.pose();
  std::vector<Pose> tool;
  for (const Pose& p : to) tool.push_back(p * T_E_T);
  std::string why;
  if (firstWallHit(from * T_E_T, tool, cfg.bin, cfg.gripper, nullptr, 0.005, &why) >= 0) return "the rod would touch a wall: " + why;
  return {};
}

std::string pathProblem(const Robot& robot, const CellConfig& cfg, const Pose& from, const rsi::Joints& q, const std::vector<Pose>& path) {
  const ReachCheck r = checkReach(robot.kinematics(), from, q, path, 0.01);
  if (!r.ok) return r.reason();
  for (const Pose& p : path)
    for (int a = 0; a < 3; ++a)
      if (p.translation()[a] < cfg.rsi.workspace_min_m[a] || p.translation()[a] > cfg.rsi.workspace_max_m[a])
        return "the flange would leave the workspace box (rsi.workspace_min_m/max_m)";
  return wallProblem(cfg, from, path);
}

bool reachHome(const Robot& robot, const CellConfig& cfg, const Pose& home, const std::string& what, rsi::Joints& q_home,
               std::string& error) {
  Pose from;
  const rsi::Joints q = jointsAt(robot, from);
  const ReachCheck r = checkReach(robot.kinematics(), from, q, {home}, 0.01);
  if (const std::string why = pathProblem(robot, cfg, from, q, {home}); !why.empty()) {
    error = "the way to " + what + ": " + why + " (start the arm above it)";
    return false;
  }
  q_home = r.joints;
  return true;
}

bool waitReady(const Robot& robot, CellWait& wait, int timeout_ms, std::string& error) {
  const int64_t until = wait.nowNs() + static_cast<int64_t>(timeout_ms) * 1'000'000;
  while (wait.nowNs() < until) {
    const RobotState s = robot.state();
    if (s.link_up && s.ready) return true;
    wait.sleepMs(2);
  }
  error = "no robot: no RSI packet within controller.robot_timeout_ms";
  return false;
}

/// One motion, waited for until the arm has followed; false with the reason otherwise.
bool moveTo(Robot& robot, CellWait& wait, const std::vector<Pose>& targets, double speed, int timeout_s,
            const std::atomic<bool>* stop, std::string& error) {
  const uint64_t id = robot.sendMotion(targets, speed);
  if (id == 0) {
    error = "the robot refused the motion: " + robot.lastRefusal();
    return false;
  }
  const int64_t until = wait.nowNs() + static_cast<int64_t>(timeout_s) * 1'000'000'000;
  const uint64_t session = robot.state().session;
  while (true) {
    const RobotState s = robot.state();
    if (!s.link_up || s.session != session) {
      error = "robot link lost during motion";
      return false;
    }
    if (s.motion_id == id && s.motion == MotionStatus::Failed) {
      error = "motion failed: " + s.failure;
      return false;
    }
    if (s.motion_id == id && s.motion == MotionStatus::Done && s.followed()) return true;
    if (stop && stop->load()) {
      bringToRest(robot, wait);
      error = "stopped";
      return false;
    }
    if (wait.nowNs() > until) {
      bringToRest(robot, wait);
      error = "the motion did not end within controller.motion_timeout_s";
      return false;
    }
    wait.sleepMs(4);
  }
}

}  // namespace cell::calib
