#include "controller/cell_wait.h"

#include <string>

namespace cell {

void CellWait::sleepMs(double ms) {
  beat();
  const int64_t before = clock_.nowNs();
  clock_.sleepUntilNs(before + static_cast<int64_t>(ms * 1e6));
  if (clock_.nowNs() != before) {
    still_since_ns_ = -1;
    return;
  }
  const int64_t real = steadyClock().nowNs();
  if (still_since_ns_ < 0) still_since_ns_ = real;
  if (static_cast<double>(real - still_since_ns_) * 1e-9 > clock_stopped_s_)
    throw ClockStopped("the cell clock has not moved for " + std::to_string(clock_stopped_s_) +
                       " s of real time (lockstep: the simulated robot no longer runs)");
}

}  // namespace cell
