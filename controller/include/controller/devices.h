#pragma once
// What the controller drives: the robot link, the two sensors and the clock. The simulated
// rig and the real cell both provide these (the robot through RsiRobot), tests a fake; the controller knows no more.
#include "common/clock.h"
#include "drivers/camera.h"
#include "drivers/line_scanner.h"
#include "controller/robot.h"

namespace cell {

struct CellDevices {
  Robot* robot = nullptr;
  Camera* camera = nullptr;
  LineScanner* scanner = nullptr;
  const Clock* clock = nullptr;
};

}  // namespace cell
