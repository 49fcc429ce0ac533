#pragma once
// What the controller drives: the robot link, the two sensors and the clock. The simulated
// rig and (later) the real cell both provide these; the controller knows no more.
#include "common/clock.h"
#include "drivers/camera.h"
#include "drivers/line_scanner.h"
#include "kuka_rsi/rsi_endpoint.h"

namespace cell {

struct CellDevices {
  rsi::RsiEndpoint* robot = nullptr;
  Camera* camera = nullptr;
  LineScanner* scanner = nullptr;
  const Clock* clock = nullptr;
};

}  // namespace cell
