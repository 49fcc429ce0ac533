#include "controller/scan_acquisition.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>

namespace cell {

const char* toString(SweepEnd e) {
  switch (e) {
    case SweepEnd::Complete: return "complete";
    case SweepEnd::ScannerFailed: return "scanner_failed";
    case SweepEnd::NoScanner: return "no_scanner";
    case SweepEnd::Refused: return "refused";
    case SweepEnd::MotionFailed: return "motion_failed";
    case SweepEnd::LinkLost: return "link_lost";
    case SweepEnd::Stopped: return "stopped";
    case SweepEnd::Paused: return "paused";
    case SweepEnd::TimedOut: return "timed_out";
  }
  return "?";
}

void bringToRest(Robot& robot, CellWait& wait) {
  robot.hold();
  waitAtRest(robot, wait);
}

bool waitAtRest(Robot& robot, CellWait& wait) {
  // The hold is taken at the robot's next cycle, which may come after the first look: until
  // then the motion still runs and nothing ramps yet. At rest: no motion running, no ramp, the
  // arm where it is told to be.
  const int64_t until = wait.nowNs() + 2'000'000'000;
  wait.sleepMs(2);
  while (true) {
    const RobotState s = robot.state();
    if (!s.link_up) return false;
    if (!s.ramping && s.motion != MotionStatus::Moving && s.followed()) return true;
    if (wait.nowNs() >= until) return false;
    wait.sleepMs(2);
  }
}

namespace {
void drainPoses(Robot& robot, std::vector<StampedPose>& out) {
  StampedPose p;
  while (robot.popPose(p)) out.push_back(p);
}

SweepRecord ended(SweepRecord r, SweepEnd e, std::string why) {
  r.end = e;
  r.reason = std::move(why);
  return r;
}
}  // namespace

SweepRecord recordSweep(Robot& robot, LineScanner& scanner, CellWait& wait, const SweepPlanned& sweep,
                        const SweepLimits& lim, const std::atomic<bool>* stop, std::vector<Profile>& profiles,
                        const std::atomic<bool>* pause) {
  SweepRecord r;
  // Stale pose samples from before the sweep are of no use.
  StampedPose stale;
  while (robot.popPose(stale)) {
  }
  const std::size_t expected = static_cast<std::size_t>(sweep.duration_s * 2.0 * lim.rate_hz) + 64;
  if (profiles.size() < expected) profiles.resize(expected);
  if (scanner.start() != DriverStatus::Ok)
    return ended(std::move(r), SweepEnd::NoScanner,
                 "the scanner does not start" + (scanner.lastError().empty() ? std::string() : ": " + scanner.lastError()));
  const ScannerCounters c0 = scanner.counters();
  const uint64_t id = robot.sendMotion({sweep.end}, sweep.peak_speed_mps);
  r.start_ns = wait.nowNs();
  if (id == 0) {
    scanner.stop();
    return ended(std::move(r), SweepEnd::Refused, "the robot refused the sweep: " + robot.lastRefusal());
  }
  const uint64_t session = robot.state().session;
  const int64_t timeout_ns = static_cast<int64_t>(lim.timeout_s * 1e9);
  std::size_t& n = r.profiles;
  SweepEnd end = SweepEnd::Complete;
  std::string why;
  while (true) {
    const RobotState s = robot.state();
    if (!s.link_up || s.session != session) {
      end = SweepEnd::LinkLost;
      why = "robot link lost during the scan";
      break;
    }
    if (stop && stop->load()) {  // SIGTERM or cellctl stop during the sweep: end it now
      end = SweepEnd::Stopped;
      why = "stopped during the scan";
      break;
    }
    if (pause && pause->load() && !(s.motion_id == id && s.motion == MotionStatus::Done)) {
      end = SweepEnd::Paused;
      why = "paused during the scan: the arm holds, the sweep is made again on resume";
      break;
    }
    if (s.motion_id == id && s.motion == MotionStatus::Failed) {
      end = SweepEnd::MotionFailed;
      why = "the scan sweep failed: " + s.failure;
      break;
    }
    // Complete when the arm has reached the end and every profile up to then is in.
    if (s.motion_id == id && s.motion == MotionStatus::Done && r.end_ns < 0) r.end_ns = wait.nowNs();
    if (r.end_ns >= 0 && (n == 0 || profiles[n - 1].stamp_ns >= r.end_ns)) break;
    if (wait.nowNs() - r.start_ns > timeout_ns) {
      end = SweepEnd::TimedOut;
      why = "the scan sweep did not end within controller.motion_timeout_s";
      break;
    }
    wait.beat();
    if (n >= profiles.size()) profiles.resize(profiles.size() * 2);
    const DriverStatus st = scanner.grab(profiles[n], lim.grab_timeout_ms);
    if (st == DriverStatus::Ok) {
      ++n;
    } else if (st == DriverStatus::Timeout) {
      if (r.end_ns >= 0) break;  // the arm is there and the scanner has nothing more
    } else {
      // A scanner fault ends the sweep at once (no spinning on a driver that fails at once).
      ++r.failures;
      end = SweepEnd::ScannerFailed;
      why = std::string("the scanner failed during the sweep (") + toString(st) + ")" +
            (scanner.lastError().empty() ? std::string() : ": " + scanner.lastError());
      break;
    }
    drainPoses(robot, r.poses);
  }
  scanner.stop();
  // Every early end but a lost link brings the arm to rest before anything else moves it.
  if (end != SweepEnd::LinkLost && end != SweepEnd::Complete) bringToRest(robot, wait);
  drainPoses(robot, r.poses);
  r.lost = scanner.counters().lost - c0.lost;
  if (end != SweepEnd::Complete) return ended(std::move(r), end, why);
  return r;
}

std::string judgeSweep(const SweepRecord& r, double rate_hz) {
  const double expected = static_cast<double>(std::max<int64_t>(0, r.end_ns - r.start_ns)) * 1e-9 * rate_hz;
  char buf[160];
  if (r.failures > 0) return "the scanner failed during the sweep";
  if (static_cast<double>(r.lost) > 0.02 * expected) {
    std::snprintf(buf, sizeof buf, "%llu profiles lost (more than 2 %% of %.0f)", static_cast<unsigned long long>(r.lost), expected);
    return buf;
  }
  if (static_cast<double>(r.profiles) < 0.9 * expected) {
    std::snprintf(buf, sizeof buf, "%zu profiles of the %.0f the sweep should give", r.profiles, expected);
    return buf;
  }
  return {};
}

}  // namespace cell
