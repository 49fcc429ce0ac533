#pragma once
// Checks of a whole configuration that no single key's range can express: what would otherwise
// fail only once the cell runs (an address that is a host name, a cycle the robot cannot run,
// a timeout shorter than the cycle, a fixed pose the arm cannot reach, a bin out of the
// workspace). Each throws ConfigError naming the key and the fix.
#include "controller/cell_config.h"

namespace cell {

void checkPlausible(const CellConfig& cfg);

}  // namespace cell
