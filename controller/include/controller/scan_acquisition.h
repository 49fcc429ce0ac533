#pragma once
// One scan sweep, recorded: the scanner's profiles and the robot's stamped flange poses while
// the arm moves from the sweep's start (where it already is) to its end, then a verdict on
// what came back. The controller plans the sweep and assembles the cloud; this piece only
// acquires and judges.
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "controller/cell_wait.h"
#include "controller/robot.h"
#include "drivers/line_scanner.h"
#include "drivers/types.h"

namespace cell {

/// How a sweep ended.
enum class SweepEnd {
  Complete,       ///< the arm reached the end and every profile up to then came in
  ScannerFailed,  ///< the scanner failed mid-sweep (the arm was brought to rest): re-scan
  NoScanner,      ///< the scanner did not start
  Refused,        ///< the robot refused the sweep motion
  MotionFailed,   ///< the motion ended short (a limit, a hold, bad values from the robot)
  LinkLost,       ///< the robot link went down (or a new session began) during the sweep
  Stopped,        ///< a stop was requested: the arm was brought to rest
  Paused,         ///< a pause was requested: the arm was brought to rest, the sweep is made again
  TimedOut,       ///< the sweep did not end within the motion timeout
};
const char* toString(SweepEnd e);

struct SweepRecord {
  SweepEnd end = SweepEnd::Complete;
  std::string reason;          ///< for every end but Complete: what happened, for a person
  std::size_t profiles = 0;    ///< valid entries at the front of the profile buffer
  std::vector<StampedPose> poses;  ///< the flange during the sweep, on the cell clock
  uint64_t lost = 0;           ///< profiles the scanner reported lost during the sweep
  int failures = 0;            ///< scanner faults (disconnect, corrupt frame)
  int64_t start_ns = 0, end_ns = -1;  ///< motion start; when the arm reached the end (-1: never)
};

struct SweepPlanned {
  Pose end;                    ///< the flange target T_B_E; the arm is at the start
  double peak_speed_mps = 0;   ///< the motion's speed cap
  double duration_s = 0;       ///< expected, for the buffer
};

struct SweepLimits {
  double rate_hz = 300;        ///< the scanner's profile rate
  int grab_timeout_ms = 100;
  double timeout_s = 60;       ///< the whole sweep
};

/// Record one sweep into `profiles` (grown as needed, reused between sweeps). Stops early on
/// `stop`, `pause` (may be null), a robot or scanner failure; the arm is at rest when it
/// returns (except on a lost link, where the robot's own handling applies).
SweepRecord recordSweep(Robot& robot, LineScanner& scanner, CellWait& wait, const SweepPlanned& sweep,
                        const SweepLimits& lim, const std::atomic<bool>* stop, std::vector<Profile>& profiles,
                        const std::atomic<bool>* pause = nullptr);

/// Is the recorded sweep good enough to perceive? A scan with gaps (more than 2 % of the
/// profiles lost, any scanner fault, fewer than 90 % of the profiles the sweep's time should
/// have given) is not trusted. Empty when accepted, else why not.
std::string judgeSweep(const SweepRecord& r, double rate_hz);

/// Hold and wait (bounded, on the cell clock) until the arm is at rest or the link is down.
void bringToRest(Robot& robot, CellWait& wait);
/// Wait (at most 2 s on the cell clock) until no motion runs, nothing ramps and the arm has
/// followed its command: false when the link went down or the time ran out first.
bool waitAtRest(Robot& robot, CellWait& wait);

}  // namespace cell
