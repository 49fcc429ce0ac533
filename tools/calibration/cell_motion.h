#pragma once
// The few motions commissioning makes on a running cell: wait for the robot, move and wait
// until the arm has followed, the joints where the arm is told to be.
#include <atomic>
#include <string>
#include <vector>

#include "controller/cell_config.h"
#include "controller/cell_wait.h"
#include "controller/robot.h"

namespace cell::calib {

/// Where the arm is told to be (`flange`) and its joints there (the IK branch nearest the reference).
rsi::Joints jointsAt(const Robot& robot, Pose& flange);
/// Wait for the RSI link and the session's start pose; false with the reason after the timeout.
bool waitReady(const Robot& robot, CellWait& wait, int timeout_ms, std::string& error);
/// Why the straight way of the tool (the flange at `from`, then `to`) would touch a bin wall, or
/// "" when it keeps clear.
std::string wallProblem(const CellConfig& cfg, const Pose& from, const std::vector<Pose>& to);
/// Why the arm cannot go from `from` (joints `q`) through `path` in straight lines: out of reach
/// or past the wrist singularity, the flange outside the workspace box, the rod against a wall;
/// "" when it can.
std::string pathProblem(const Robot& robot, const CellConfig& cfg, const Pose& from, const rsi::Joints& q, const std::vector<Pose>& path);
/// The way from where the arm is told to be to `home` (`what` names it in the reason): the
/// joints at home when it can be made, false with the reason otherwise.
bool reachHome(const Robot& robot, const CellConfig& cfg, const Pose& home, const std::string& what, rsi::Joints& q_home,
               std::string& error);
/// One motion through `targets`, waited for until the arm has followed; false with the reason.
bool moveTo(Robot& robot, CellWait& wait, const std::vector<Pose>& targets, double speed, int timeout_s,
            const std::atomic<bool>* stop, std::string& error);

}  // namespace cell::calib
