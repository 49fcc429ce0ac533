#include "controller/cell_controller.h"

#include "perception/bin_locate.h"
#include "controller/transit.h"

#include "controller/held_motion.h"
#include "controller/picked_areas.h"
#include "controller/reachability.h"
#include "kuka_rsi/rsi_cycle.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <nlohmann/json.hpp>
#include <thread>

#include "controller/pick_record.h"
#include "controller/scan_acquisition.h"
#include "kuka_rsi/trajectory.h"
#include "controller/scan_plan.h"
#include "perception/disturbance.h"
#include "perception/scan_assembler.h"

namespace cell {

const char* toString(State s) {
  switch (s) {
    case State::Init: return "Init";
    case State::WaitRobot: return "WaitRobot";
    case State::Scan: return "Scan";
    case State::Segment: return "Segment";
    case State::Fit: return "Fit";
    case State::Check: return "Check";
    case State::Pick: return "Pick";
    case State::Place: return "Place";
    case State::DisturbanceCheck: return "DisturbanceCheck";
    case State::Done: return "Done";
    case State::Paused: return "Paused";
    case State::Fault: return "Fault";
  }
  return "?";
}

bool transitionAllowed(State from, State to) {
  if (to == State::Fault) return from != State::Done;
  if (to == State::Paused || from == State::Paused) return from != State::Done && to != State::Done;
  switch (from) {
    case State::Init: return to == State::WaitRobot;
    case State::WaitRobot: return to == State::Scan;
    case State::Scan: return to == State::Segment || to == State::Scan;
    case State::Segment: return to == State::Fit || to == State::Done || to == State::Scan;
    case State::Fit: return to == State::Check;
    case State::Check: return to == State::Pick || to == State::Scan || to == State::Done || to == State::DisturbanceCheck;
    case State::Pick: return to == State::Place || to == State::Check || to == State::Scan;  // Scan: left for a new bin
    case State::Place: return to == State::Check;
    case State::DisturbanceCheck: return to == State::Check || to == State::Scan;
    case State::Done:
    case State::Fault:
    case State::Paused: return false;
  }
  return false;
}

namespace {
double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

CellController::CellController(const CellConfig& cfg, CellDevices dev, Journal& journal, CellObserver obs)
    : cfg_(cfg), dev_(dev), journal_(journal), obs_(std::move(obs)), wait_(*dev.clock),
      camera_model_(cfg.camera.intrinsics.k) {
  T_E_T_ = cfg.frames.T_E_T.pose();
  T_T_E_ = T_E_T_.inverse();
  traj_limits_ = rsi::trajectoryLimits(cfg.rsi);
}

void CellController::transition(State to, const std::string& why) {
  const State from = state();
  if (!transitionAllowed(from, to)) {
    const std::string msg = std::string("illegal transition ") + toString(from) + " -> " + toString(to);
    spdlog::error("cell: {}", msg);
    stats_.fault = msg;
    to = State::Fault;
  }
  spdlog::info("cell: {} -> {}{}{}", toString(from), toString(to), why.empty() ? "" : ": ", why);
  if (obs_.on_transition) obs_.on_transition(from, to, why);
  ++stats_.transitions;
  state_.store(to, std::memory_order_release);
}

State CellController::act(State s) {
  // Where the cell's time goes, on the cell clock (virtual in lockstep), by what each state does.
  const int64_t t0 = wait_.nowNs();
  view_s_ = 0;
  in_pick_place_ = s == State::Pick || s == State::Place;
  // A pick planned during the place serves only the Check right after it.
  if (s != State::Check) planned_.valid = false;
  const State next = dispatch(s);
  const double dt = static_cast<double>(wait_.nowNs() - t0) * 1e-9;
  in_pick_place_ = false;
  TimeBook& b = stats_.time;
  switch (s) {
    case State::Scan: b.scans_s += dt; break;
    case State::Segment:  // the scan's view, taken here once the scan holds something, is the scan's
      b.scans_s += view_s_;
      b.perception_s += dt - view_s_;
      break;
    case State::Fit: b.perception_s += dt; break;
    case State::Check: b.planning_s += dt; break;
    case State::DisturbanceCheck: b.camera_s += dt; break;
    case State::Pick:
    case State::Place: b.pick_place_s += dt; break;
    default: b.other_s += dt;
  }
  return next;
}

State CellController::dispatch(State s) {
  switch (s) {
    case State::Init: return doInit();
    case State::WaitRobot: return doWaitRobot();
    case State::Scan: return doScan();
    case State::Segment: return doSegment();
    case State::Fit: return doFit();
    case State::Check: return doCheck();
    case State::Pick: return doPick();
    case State::Place: return doPlace();
    case State::DisturbanceCheck: return doDisturbance();
    case State::Done:
    case State::Fault:
    case State::Paused: return s;
  }
  return s;
}

State CellController::step() {
  wait_.beat();
  const State s = state();
  if (s == State::Done || s == State::Fault || s == State::Paused) return s;
  try {
    const State next = act(s);
    if (left_for_new_bin_) {
      // The motion went back out the way it came: the step is left, the new bin scanned.
      left_for_new_bin_ = false;
      stats_.fault.clear();
      new_bin_pending_ = false;
      forgetBin();
      transition(State::Scan, "a new bin was said while the arm was held on its way: it went back out, the new bin is scanned");
      return state();
    }
    if (next != s || s == State::Scan)
      transition(next, next == State::Fault ? stats_.fault : next == State::Paused ? hold_reason_ : std::string());
    hold_reason_.clear();  // said once, with the transition it explains
  } catch (const std::exception& e) {
    stats_.fault = std::string("exception: ") + e.what();
    transition(State::Fault, stats_.fault);
  }
  if (state() == State::Fault) dev_.robot->hold();
  return state();
}

State CellController::run(const std::atomic<bool>& stop, std::atomic<bool>* pause) {
  Controls c;
  c.pause = pause;
  return run(stop, c);
}

State CellController::run(const std::atomic<bool>& stop, const Controls& controls) {
  stop_ = &stop;
  controls_ = controls;
  const int64_t t_start = wait_.nowNs();
  const std::atomic<bool>* pause = controls.pause;
  if (journal_.partOnGripper()) {
    // A run ended with the cup sucking: nothing moves until someone has looked.
    paused_from_ = state();
    transition(State::Paused, "a part may be on the gripper (" + journal_.gripperReason() +
                                  "): clear the gripper, then run 'cellctl ack-gripper'");
    while (journal_.partOnGripper() && !stop.load()) {
      if (controls.ack_gripper && controls.ack_gripper->exchange(false)) {
        if (!journal_.ackGripper("cellctl ack-gripper"))
          spdlog::error("cell: cannot journal the gripper's acknowledge: {}", journal_.lastError());
        break;
      }
      wait_.beat();
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (!stop.load()) transition(paused_from_, "the gripper was cleared by the operator");
  }
  while (state() != State::Done && state() != State::Fault) {
    // A new bin said under a paused cell is taken before anything else the loop sees next: a
    // resume or a stop that follows it at once must not lose it (the stop and the pause are
    // read first, so a new bin said before them is seen with them). If its header cannot be
    // written the cell stays paused (the operator sees why) and tries again.
    const bool stop_now = stop.load();
    const bool pause_now = pause && pause->load();
    if (new_bin_deferred_ && state() != State::Paused) {
      // Said while the arm was held carrying a part: the part has been placed (and journaled
      // with the bin it came from); now the new bin's segment, and its scan. If the header
      // cannot be written the cell pauses until it can.
      if (takeNewBin()) {
        new_bin_pending_ = false;
        forgetBin();
        transition(State::Scan, "a new bin: the part held was placed, the new bin is scanned");
      } else {
        paused_from_ = state();
        transition(State::Paused, "the new bin cannot be journaled: " + new_bin_error_);
      }
      continue;
    }
    const bool new_bin_waits = state() == State::Paused && !takeNewBin();
    if (stop_now) {
      spdlog::info("cell: stop requested in {}", toString(state()));
      stats_.fault = "stopped by request";
      transition(State::Fault, stats_.fault);
      break;
    }
    if (pause_now || new_bin_waits) {
      // Pause between steps (a motion on its way was held in it: sendAndWait).
      if (state() != State::Paused) {
        paused_from_ = state();
        transition(State::Paused, "pause requested");
      }
      wait_.beat();
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    if (state() == State::Paused) {
      // A new bin is scanned afresh, unless the link was not up yet (the scan follows anyway).
      const bool rescan = new_bin_pending_ && paused_from_ != State::Init && paused_from_ != State::WaitRobot;
      if (new_bin_pending_) forgetBin();
      new_bin_pending_ = false;
      transition(rescan ? State::Scan : paused_from_, rescan ? "resumed with a new bin" : "resumed");
    }
    step();
  }
  stats_.run_s = static_cast<double>(wait_.nowNs() - t_start) * 1e-9;
  holdAndStop(2000);
  if (vacuum_on_) {
    // The run ended with the cup sucking: the part may hang on it (or have fallen anywhere
    // when the air went). Written at once; the next start waits for the operator.
    stats_.part_on_gripper = true;
    const std::string reason = stats_.fault.empty() ? std::string("the run ended during a pick") : stats_.fault;
    if (!journal_.markPartOnGripper(reason))
      spdlog::error("cell: the part may be on the gripper, and the journal cannot say so: {}", journal_.lastError());
    spdlog::warn("cell: the vacuum was on when the run ended ({}): a part may be on the gripper", reason);
  }
  return state();
}

bool CellController::noticeNewBin() {
  if (new_bin_deferred_) return true;
  if (!controls_.new_bin || !controls_.new_bin->load()) return false;
  deferred_bin_id_ = controls_.new_bin_id ? controls_.new_bin_id() : std::string("new bin");
  new_bin_deferred_ = true;
  controls_.new_bin->store(false);
  return true;
}

bool CellController::takeNewBin() {
  if (!noticeNewBin()) return true;
  const std::string id = deferred_bin_id_;
  try {
    journal_.openBin(id, true);
    new_bin_deferred_ = false;
    spdlog::info("cell: new bin '{}' (journal segment {}); it is scanned afresh on resume", id, journal_.state().segments);
    new_bin_pending_ = true;
    new_bin_error_.clear();
    return true;
  } catch (const std::exception& e) {
    if (new_bin_error_ != e.what()) {
      new_bin_error_ = e.what();
      spdlog::error("cell: the new bin cannot be journaled, the cell stays paused: {}", new_bin_error_);
    }
    return false;
  }
}

void CellController::forgetBin() {
  candidates_.clear();
  current_ = -1;
  planned_.valid = false;
  changed_ = {};
  partial_ = {};
  unseen_ = {};
  have_scan_geo_ = false;  // no partial scan merged into the old bin's cloud
  have_view_ = false;
  view_pending_ = false;
  moved_px_ = {};
  unimaged_.clear();
  unimaged_picked_.clear();
  complementary_ = false;
  scans_without_pick_ = 0;
  pile_top_z_ = -std::numeric_limits<double>::infinity();
}

void CellController::setVacuum(bool on) {
  dev_.robot->setVacuum(on);
  vacuum_on_ = on;
}

void CellController::holdAndStop(int timeout_ms) {
  dev_.robot->hold();
  dev_.robot->requestStop();
  // The arm ramps to rest within its limits, then the robot's stop goes out; the link is kept
  // answered until the robot has seen it and gone silent.
  const int64_t until = wait_.nowNs() + static_cast<int64_t>(timeout_ms) * 1'000'000;
  try {
    while (dev_.robot->state().link_up && wait_.nowNs() < until) wait_.sleepMs(2);
  } catch (const ClockStopped& e) {
    spdlog::warn("cell: {}", e.what());
  }
}

namespace {
// A motion makes progress while its command or the arm moves; both standing still short of
// the end for long enough is a stall (a robot that stopped following, a command that stopped
// advancing).
class ProgressWatch {
 public:
  ProgressWatch(const RobotState& s, int64_t now_ns) { mark(s, now_ns); }
  /// How long nothing has moved, in seconds.
  double stillFor(const RobotState& s, int64_t now_ns) {
    constexpr double kMoveM = 1e-4, kTurnRad = 2e-4;
    if ((s.actual.translation() - actual_.translation()).norm() > kMoveM ||
        (s.commanded.translation() - commanded_.translation()).norm() > kMoveM ||
        Eigen::AngleAxisd(s.commanded.linear().transpose() * commanded_.linear()).angle() > kTurnRad)
      mark(s, now_ns);
    return static_cast<double>(now_ns - since_ns_) * 1e-9;
  }

 private:
  void mark(const RobotState& s, int64_t now_ns) {
    actual_ = s.actual;
    commanded_ = s.commanded;
    since_ns_ = now_ns;
  }
  Pose actual_, commanded_;
  int64_t since_ns_ = 0;
};
}  // namespace

bool CellController::move(const std::vector<Pose>& all_targets, const std::vector<rsi::SegmentOptions>& all_legs,
                          const HeldPart* held) {
  Pose start;
  const rsi::Joints q = currentJoints(start);
  // A waypoint where the arm already is (a safe pose that is the approach pose, a rise of
  // nothing) is dropped: a segment of no length would hold its corners to a millisecond's
  // blend. It stops where either of the two stopped.
  std::vector<Pose> targets;
  std::vector<rsi::SegmentOptions> legs;
  for (std::size_t i = 0; i < all_targets.size(); ++i) {
    rsi::SegmentOptions leg = i < all_legs.size() ? all_legs[i] : rsi::SegmentOptions{};
    const Pose& prev = targets.empty() ? start : targets.back();
    const bool same = (all_targets[i].translation() - prev.translation()).norm() < 1e-7 &&
                      Eigen::AngleAxisd(prev.linear().transpose() * all_targets[i].linear()).angle() < 1e-7;
    if (same && i + 1 < all_targets.size()) {
      if (!targets.empty()) legs.back().via = legs.back().via && leg.via;
      continue;
    }
    if (same && !targets.empty()) {
      legs.back().via = false;  // the last target was where the one before it ended
      continue;
    }
    // A waypoint passed in a straight line (no turn before or after it) is no corner at all:
    // the two segments are one.
    if (!targets.empty() && legs.back().via && !(legs.back().straight_tail_m > 0) && !(leg.straight_head_m > 0)) {
      const Pose& a = targets.size() > 1 ? targets[targets.size() - 2] : start;
      const Pose& b = targets.back();
      if (inLine(a, b, all_targets[i])) {
        leg.straight_head_m = legs.back().straight_head_m;
        targets.back() = all_targets[i];
        legs.back() = leg;
        continue;
      }
    }
    targets.push_back(all_targets[i]);
    legs.push_back(leg);
  }
  // No axis faster than its own limit: a segment's speed is capped where its path needs it
  // (near a singularity a small Cartesian step is a large turn of A4 or A6). The same walk
  // gives the joints the arm will have at the end (Cartesian mode reports none): the next
  // motion starts from them.
  std::vector<double> caps;
  std::optional<rsi::Joints> end_joints;
  axisSpeedCap(dev_.robot->kinematics(), start, q, targets, cfg_.rsi.kinematics.max_speed_dps, 0.02, &caps, &end_joints);
  const double vmax = cfg_.rsi.limits.max_velocity_mps;
  std::vector<rsi::SegmentOptions> opts(targets.size());
  bool any_via = false;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    if (i < legs.size()) opts[i] = legs[i];
    opts[i].cap_mps = caps[i] < vmax ? caps[i] : 0.0;
    opts[i].via = i + 1 < targets.size() && opts[i].via;
    any_via = any_via || opts[i].via;
  }
  if (any_via) {
    std::vector<rsi::SegmentOptions> blended = opts;
    if (blendClear(start, targets, blended, held)) {
      opts = blended;
      ++stats_.blended_motions;
    } else {
      for (auto& o : opts) o.via = false;
      ++stats_.blends_refused;
    }
  }
  known_joints_.valid = end_joints.has_value();
  if (end_joints) {
    known_joints_.flange = targets.back();
    known_joints_.q = *end_joints;
  }
  return sendAndWait(start, targets, opts, held);
}

bool CellController::blendClear(const Pose& start, const std::vector<Pose>& targets, std::vector<rsi::SegmentOptions>& opts,
                                const HeldPart* held) const {
  // The path the robot will follow, built here as the endpoint builds it. A corner is blended
  // only where both of its straight segments keep the rod and the held part clear of the walls
  // and the rounded corner does too; the whole path must stay in the arm's reach.
  const int n = static_cast<int>(targets.size());
  auto clearance = [&](const Pose& flange) { return wallClearance(flange * T_E_T_, cfg_.bin, cfg_.gripper, held); };
  Pose from = start;
  for (int i = 0; i < n; ++i) {
    const bool clear = minWallClearance(from * T_E_T_, {targets[static_cast<std::size_t>(i)] * T_E_T_}, cfg_.bin, cfg_.gripper, held, 0.005) >= 0;
    if (!clear) {
      if (i > 0) opts[static_cast<std::size_t>(i) - 1].via = false;
      opts[static_cast<std::size_t>(i)].via = false;
    }
    from = targets[static_cast<std::size_t>(i)];
  }
  rsi::Trajectory t;
  for (int round = 0; round < n; ++round) {
    if (!t.build(start, targets.data(), n, traj_limits_, 1, opts.data())) return false;
    bool changed = false;
    for (int i = 0; i + 1 < n; ++i) {
      if (!opts[static_cast<std::size_t>(i)].via) continue;
      const double t0 = t.segmentStart(i + 1), t1 = t.segmentEnd(i);
      for (double ts = t0; ts <= t1 + 1e-9; ts += 0.005) {
        if (clearance(t.sample(ts)) < 0) {
          spdlog::debug("cell: the blend at waypoint {} would touch a wall; stopping there", i + 1);
          opts[static_cast<std::size_t>(i)].via = false;
          changed = true;
          break;
        }
      }
    }
    if (!changed) break;
  }
  bool any = false;
  for (const auto& o : opts) any = any || o.via;
  if (!any) return false;
  std::vector<Pose> path;
  for (double ts = 0;; ts += 0.01) {
    path.push_back(t.sample(std::min(ts, t.duration())));
    if (ts >= t.duration()) break;
  }
  Pose f;
  const rsi::Joints q = currentJoints(f);
  const ReachCheck r = checkReach(dev_.robot->kinematics(), f, q, path);
  if (!r.ok) spdlog::debug("cell: a blended path leaves the arm's reach ({}); stopping at its waypoints", r.reason());
  return r.ok;
}

bool CellController::sendAndWait(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& opts,
                                 const HeldPart* held) {
  uint64_t id = dev_.robot->sendMotion(targets, 0.0, opts);
  if (id == 0) {
    stats_.fault = "the robot refused the motion: " + dev_.robot->lastRefusal();
    return false;
  }
  const int64_t t0 = wait_.nowNs();
  bool leaving = false;  // going back out for a new bin
  bool paused = false;   // held on its way: its time is not the motion's
  // Back out where the motion began: the step is left (step() scans the new bin).
  const auto leftForNewBin = [&] {
    stats_.fault = "left for a new bin";
    left_for_new_bin_ = true;
    return false;
  };
  while (true) {
    const MotionEnd end = waitMotion(id);
    if (end == MotionEnd::Failed) return false;
    if (end == MotionEnd::Reached) {
      if (!leaving) break;
      return leftForNewBin();
    }
    paused = true;
    const HoldEnd h = holdForPause();
    if (h == HoldEnd::Stopped) return false;
    // On from where the arm stands, along the path it was on: the rest of it, or (a new bin,
    // the cup empty) back through the waypoints it passed. Held again on the way back, it
    // goes on back.
    waitAtRest(*dev_.robot, wait_);  // normally at rest already (holdForPause waited for it)
    Pose at;
    currentJoints(at);
    const int k = heldSegment(start, targets, at);
    leaving = leaving || (h == HoldEnd::ResumedNewBin && !vacuum_on_);
    // The first leg is a chord from the held pose: where it would cut a corner into a wall
    // (held in a blend, or where the ramp left the path), the way goes through the corner.
    HeldWay way;
    std::string why;
    bool clear = false;
    const double held_clearance = wallClearance(at * T_E_T_, cfg_.bin, cfg_.gripper, held);
    for (const int kk : leaving ? std::array<int, 2>{k, k + 1} : std::array<int, 2>{k, k - 1}) {
      if (kk < 0 || kk > static_cast<int>(targets.size())) continue;
      way = leaving ? wayBack(start, targets, opts, kk) : wayForward(targets, opts, kk);
      while (!way.targets.empty() && (way.targets.front().translation() - at.translation()).norm() < 1e-6 &&
             Eigen::AngleAxisd(at.linear().transpose() * way.targets.front().linear()).angle() < 1e-6) {
        way.targets.erase(way.targets.begin());  // held where this waypoint is
        way.options.erase(way.options.begin());
      }
      why.clear();
      clear = way.targets.empty() ||
              firstWallHit(at * T_E_T_, {way.targets.front() * T_E_T_}, cfg_.bin, cfg_.gripper, held, 0.005, &why) < 0;
      if (!clear && held_clearance > -cfg_.gripper.clearance_m) {
        // The hold's ramp (straight on, off a blend's curve) may have ended inside the walls'
        // margin, not in a wall: a leg that comes no closer than it already is goes out of it.
        clear = minWallClearance(at * T_E_T_, {way.targets.front() * T_E_T_}, cfg_.bin, cfg_.gripper, held, 0.005) >=
                held_clearance - 1e-4;
      }
      if (clear) break;
    }
    if (!clear) {
      std::string way_text;
      for (const Pose& t : targets) way_text += fmt::format(" ({:.3f} {:.3f} {:.3f})", t.translation().x(), t.translation().y(), t.translation().z());
      spdlog::warn("cell: held at ({:.3f} {:.3f} {:.3f}) on segment {} of the way from ({:.3f} {:.3f} {:.3f}) through{}, clearance {:.4f} m",
                   at.translation().x(), at.translation().y(), at.translation().z(), k, start.translation().x(),
                   start.translation().y(), start.translation().z(), way_text, held_clearance);
      stats_.fault = "cannot go on from where the arm was held: the way to the next waypoint would touch " + why;
      return false;
    }
    if (way.targets.empty()) {
      if (!leaving) break;
      return leftForNewBin();
    }
    spdlog::info("cell: {} from where the arm was held ({} waypoint{})", leaving ? "going back out for the new bin" : "going on",
                 way.targets.size(), way.targets.size() == 1 ? "" : "s");
    id = dev_.robot->sendMotion(way.targets, 0.0, way.options);
    if (id == 0) {
      stats_.fault = "the robot refused the motion on from where it was held: " + dev_.robot->lastRefusal();
      return false;
    }
  }
  // The floor of a motion the arm made: the same path at the fastest the limits allow, rest to
  // rest between the waypoints it stops at (a run through vias as one straight stretch of the
  // same length).
  Pose from = start;
  double length = 0, angle = 0, cap = 0, floor = 0;
  std::string legs;  // for the debug log: each leg's displacement, turn and via
  const bool debug = spdlog::should_log(spdlog::level::debug);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const Pose& t = targets[i];
    length += (t.translation() - from.translation()).norm();
    angle += Eigen::AngleAxisd(from.linear().transpose() * t.linear()).angle();
    cap = std::max(cap, opts[i].cap_mps > 0 ? opts[i].cap_mps : cfg_.rsi.limits.max_velocity_mps);  // the run's fastest
    if (debug) {
      const Eigen::Vector3d d = t.translation() - from.translation();
      legs += fmt::format(" [{:+.3f} {:+.3f} {:+.3f} m, {:.0f} deg{}]", d.x(), d.y(), d.z(),
                          rad2deg(Eigen::AngleAxisd(from.linear().transpose() * t.linear()).angle()), opts[i].via ? ", via" : "");
    }
    if (!opts[i].via) {
      const double f = rsi::Trajectory::fastestDuration(length, angle, cfg_.rsi.limits, cap);
      stats_.time.floor_s += f;
      floor += f;
      length = angle = cap = 0;
    }
    from = t;
  }
  const double took = static_cast<double>(wait_.nowNs() - t0) * 1e-9;
  if (!paused && floor >= 0.3) stats_.worst_motion_vs_floor = std::max(stats_.worst_motion_vs_floor, took / floor);
  if (debug)
    spdlog::debug("cell: {} motion of {} legs took {:.3f} s, floor {:.3f} s:{}", toString(state()), targets.size(), took, floor,
                  legs);
  return true;
}

CellController::HoldEnd CellController::holdForPause() {
  bringToRest(*dev_.robot, wait_);  // decelerates within the limits, on the path's tangent
  paused_from_ = state();
  transition(State::Paused, "pause requested: the arm holds where it was on its way; it goes on from there on resume");
  // A new bin said now is journaled at once, unless the cup holds a part: that part is placed
  // first and journaled with the bin it came from, then the new bin's segment begins.
  // The stop and the pause are read before the new bin: one said before a resume is seen.
  auto newBin = [&] { return vacuum_on_ ? (noticeNewBin(), true) : takeNewBin(); };
  bool stopped = false;
  while (true) {
    stopped = stopRequested();
    const bool paused = pauseRequested();
    const bool journaled = newBin();
    if (stopped || (!paused && journaled)) break;
    wait_.beat();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (stopped) {
    if (new_bin_deferred_) takeNewBin();  // the part is not placed now: the new bin is not lost
    stats_.fault = "stopped by request";
    return HoldEnd::Stopped;
  }
  const bool new_bin = new_bin_pending_ || new_bin_deferred_;
  transition(paused_from_, new_bin ? "resumed with a new bin" : "resumed");
  return new_bin ? HoldEnd::ResumedNewBin : HoldEnd::Resumed;
}

CellController::MotionEnd CellController::waitMotion(uint64_t id) {
  const int64_t t0 = wait_.nowNs();
  int64_t done_at = -1;  // when the command reached its end: the rest is the arm settling
  struct Book {
    CellController& c;
    const int64_t& t0;
    const int64_t& done_at;
    ~Book() {
      if (!c.in_pick_place_ || c.in_retry_) return;
      const int64_t end = c.wait_.nowNs(), d = done_at < 0 ? end : done_at;
      c.stats_.time.motion_s += static_cast<double>(d - t0) * 1e-9;
      c.stats_.time.settle_s += static_cast<double>(end - d) * 1e-9;
    }
  } book{*this, t0, done_at};
  const int64_t timeout_ns = static_cast<int64_t>(cfg_.controller.motion_timeout_s) * 1'000'000'000;
  RobotState s = dev_.robot->state();
  const uint64_t session = s.session;
  ProgressWatch watch(s, t0);
  while (true) {
    s = dev_.robot->state();
    // A robot that went silent and came back between two looks has started a new RSI session
    // (the endpoint dropped the motion and latched a new start pose): a lost link too.
    if (!s.link_up || s.session != session) {
      stats_.fault = s.link_up ? "robot link lost during motion (the robot went silent and came back)"
                               : "robot link lost during motion";
      return MotionEnd::Failed;
    }
    if (s.motion_id == id && s.motion == MotionStatus::Failed) {
      // Refused by the endpoint or ended short of its target (a limit, bad values from the
      // robot, a hold): never reported as reached.
      stats_.fault = "motion failed: " + s.failure;
      return MotionEnd::Failed;
    }
    if (s.motion_id == id && s.motion == MotionStatus::Done && done_at < 0) done_at = wait_.nowNs();
    if (s.motion_id == id && s.motion == MotionStatus::Done && s.followed()) {
      if (plan_during_motion_) {  // a motion too short to plan in: planned now
        plan_during_motion_ = false;
        planAhead(plan_target_);
      }
      return MotionEnd::Reached;
    }
    if (plan_during_motion_ && s.motion_id == id) {
      plan_during_motion_ = false;
      planAhead(plan_target_);
    }
    if (stopRequested()) {
      stats_.fault = "stopped during motion";
      return MotionEnd::Failed;
    }
    // A pause holds a motion still on its way (one whose command has ended only settles).
    if (pauseRequested() && !(s.motion_id == id && s.motion == MotionStatus::Done)) return MotionEnd::Paused;
    const int64_t now = wait_.nowNs();
    const double still = watch.stillFor(s, now);
    if (still > cfg_.controller.stall_timeout_s) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "motion stalled: neither the command nor the arm moved for %.1f s (motion %s, the arm %.1f mm "
                    "from the command)",
                    still, s.motion_id == id ? toString(s.motion) : "not taken",
                    (s.actual.translation() - s.commanded.translation()).norm() * 1e3);
      stats_.fault = buf;
      bringToRest(*dev_.robot, wait_);
      return MotionEnd::Failed;
    }
    if (now - t0 > timeout_ns) {
      stats_.fault = "motion timed out";
      bringToRest(*dev_.robot, wait_);
      return MotionEnd::Failed;
    }
    wait_.sleepMs(1.0);  // on the cell clock: in lockstep this is what lets time pass
  }
}

bool CellController::moveTool(const std::vector<Pose>& tool_targets, const std::vector<rsi::SegmentOptions>& legs) {
  std::vector<Pose> flange;
  flange.reserve(tool_targets.size());
  for (const auto& t : tool_targets) flange.push_back(t * T_T_E_);
  return move(flange, legs);
}

bool CellController::waitVacuum(bool expect, int ms) {
  const int64_t t0 = wait_.nowNs();
  const int64_t until = t0 + static_cast<int64_t>(ms) * 1'000'000;
  struct Book {
    CellController& c;
    int64_t t0;
    ~Book() {
      if (c.in_pick_place_ && !c.in_retry_) c.stats_.time.vacuum_s += static_cast<double>(c.wait_.nowNs() - t0) * 1e-9;
    }
  } book{*this, t0};
  while (wait_.nowNs() < until) {
    if (dev_.robot->state().vacuum_sensor == expect) return true;
    wait_.sleepMs(2);
  }
  return dev_.robot->state().vacuum_sensor == expect;
}

bool CellController::grabView(Image& out) {
  if (!move({viewPose()})) {
    spdlog::warn("cell: cannot reach the view pose: {}", stats_.fault);
    return false;
  }
  for (int attempt = 0; attempt < 2; ++attempt) {
    const DriverStatus st = dev_.camera->grab(out, cfg_.camera.timeout_ms);
    if (st == DriverStatus::Ok) return true;
    const std::string why = dev_.camera->lastError();
    spdlog::warn("cell: camera grab failed: {}{}{}", toString(st), why.empty() ? "" : ": ", why);
    if (st == DriverStatus::Disconnected || st == DriverStatus::NotStarted) dev_.camera->start();
  }
  ++stats_.camera_failures;
  return false;
}

State CellController::doInit() {
  // The camera first: a scanner and a camera that were given the same address would
  // otherwise fight over the device's control channel.
  DriverStatus s = dev_.camera->open();
  if (s != DriverStatus::Ok) {
    stats_.fault = std::string("cannot open the camera (") + toString(s) + "): " + dev_.camera->lastError();
    return State::Fault;
  }
  s = dev_.scanner->open();
  if (s != DriverStatus::Ok) {
    stats_.fault = std::string("cannot open the scanner (") + toString(s) + "): " + dev_.scanner->lastError();
    return State::Fault;
  }
  dev_.camera->start();
  return State::WaitRobot;
}

State CellController::doWaitRobot() {
  const int64_t until = wait_.nowNs() + static_cast<int64_t>(cfg_.controller.robot_timeout_ms) * 1'000'000;
  // A robot cycle first: in lockstep the link is then seen up at the same simulated time in
  // every run, whether or not its first packet came before this look.
  wait_.sleepMs(2);
  while (wait_.nowNs() < until) {
    const RobotState s = dev_.robot->state();
    if (s.link_up && s.ready) {
      // The fixed poses of the cell must be in reach, or nothing can work: say which.
      Pose from;
      const rsi::Joints q = currentJoints(from);
      const std::vector<Pose> fixed = {viewPose(), cfg_.controller.place_pose.pose()};
      const ReachCheck r = checkReach(dev_.robot->kinematics(), from, q, fixed);
      if (!r.ok) {
        stats_.fault = std::string("the ") + (r.waypoint == 0 ? "camera.view_pose" : "controller.place_pose") +
                       " is out of the arm's reach from its current pose: " + r.reason() +
                       " (check rsi.kinematics and the poses)";
        return State::Fault;
      }
      return State::Scan;
    }
    wait_.sleepMs(2);
  }
  stats_.fault = "no robot: no RSI packet within controller.robot_timeout_ms";
  return State::Fault;
}

bool CellController::goToSweepStart(const ScanSweep& sweep) {
  Pose from;
  const rsi::Joints q = currentJoints(from);
  ReachCheck r = checkReach(dev_.robot->kinematics(), from, q, {sweep.start, sweep.end});
  if (!r.ok) {
    // The arm may have come out of a pick in a configuration (joint branch) from which the
    // sweep is not continuous: go through the view pose, which is checked at start.
    const ReachCheck via = checkReach(dev_.robot->kinematics(), from, q, {viewPose(), sweep.start, sweep.end});
    if (via.ok) {
      spdlog::info("cell: the scan sweep is not continuous from the current pose ({}); going through the view pose",
                   r.reason());
      if (!move({viewPose()})) return false;
      r = via;
    }
  }
  if (!r.ok) {
    stats_.fault = std::string("the ") + (complementary_ ? "complementary " : "") + "scan sweep is out of the arm's reach: " +
                   r.reason() + " (check scan.flange_height_m, scan.abc_deg and rsi.kinematics)";
    return false;
  }
  return move({sweep.start});
}

State CellController::doScan() {
  ++stats_.scans;
  // Only what changed since the last scan (the picked objects and those the image saw move),
  // on the same line as the scan it is merged into; the whole bin when that is most of it, when
  // the side changes, or when there is no scan to merge into.
  // The confirmation of an empty bin from the other side covers only what the last sweep did
  // not see; that sweep is perceived on its own (a cloud from the other side is not merged).
  partial_ = {};
  const double half = cfg_.bin.inner_size_m[1] / 2 + cfg_.scan.margin_m;
  auto within = [&](const Span& w) {
    const double y0 = std::max(-half, w.y0), y1 = std::min(half, w.y1);
    if (y1 - y0 < kPartialMaxShare * 2 * half) partial_ = {y0, y1};
  };
  if (complementary_ && unseen_.valid()) within(unseen_);
  else if (changed_.valid() && !complementary_ && !last_sweep_complementary_ && have_scan_geo_ && cloud_.rows > 0)
    within({changed_.y0 - kChangeMarginM, changed_.y1 + kChangeMarginM});
  changed_ = {};
  unseen_ = {};
  const ScanSweep full = planSweep(cfg_.bin, cfg_.scan, complementary_);
  ScanSweep sweep = partial_.valid() ? partialSweep(full, cfg_.bin, partial_.y0, partial_.y1) : full;
  // From the end that makes the way there and on to the view pose (next when the scan holds
  // something) the shorter.
  Pose from;
  currentJoints(from);
  sweep = nearerWay(sweep, from.translation(), viewPose().translation());
  if (partial_.valid()) {
    ++stats_.partial_scans;
    if (complementary_)
      spdlog::info("cell: sweeping bin y {:.3f} .. {:.3f} m from the other side (what the last sweep did not see)", partial_.y0, partial_.y1);
    else
      spdlog::info("cell: re-scanning bin y {:.3f} .. {:.3f} m (what changed), the rest is unchanged", partial_.y0, partial_.y1);
  }
  last_sweep_complementary_ = complementary_;
  if (complementary_) ++stats_.complementary_scans;
  const int64_t t_way = wait_.nowNs();
  if (!goToSweepStart(sweep)) return State::Fault;
  scan_way_s_ = static_cast<double>(wait_.nowNs() - t_way) * 1e-9;
  scan_geo_.T_B_E_start = full.start;
  scan_geo_.direction = (full.end.translation() - full.start.translation()).normalized();
  scan_geo_.T_E_L = cfg_.frames.T_E_L.pose();
  have_scan_geo_ = true;
  return acquireScan(sweep);
}

bool CellController::nearChange(const perception::Detection& d, const Pose* T_B_T,
                                const std::vector<perception::Detection>& changed) const {
  // The objects as capsules (a standing one down to the floor), and the rod on its way to this
  // one (when given): closer than the gap to one that was picked or pressed on, it, or what
  // touched that one, may have moved into the way.
  // A standing object is as wide below its top as the transit takes it (a bottle under its cap).
  const double standing = cfg_.controller.standing_body_radius_m;
  const HeldPart me = heldPart(d, Pose::Identity(), cfg_.bin, 0.0, standing);
  const double rod = cfg_.gripper.rod_radius_m + cfg_.gripper.clearance_m;
  for (const perception::Detection& o : changed) {
    const HeldPart other = heldPart(o, Pose::Identity(), cfg_.bin, 0.0, standing);
    const double gap = cfg_.controller.disturbance_gap_m + other.radius;
    // Written so that a distance that is not a number counts as near (the camera looks).
    if (!(segmentDistance(me.a_T, me.b_T, other.a_T, other.b_T) - me.radius >= gap)) return true;
    if (!T_B_T) continue;
    const Eigen::Vector3d tip = T_B_T->translation(), back = tip - cfg_.gripper.rod_length_m * T_B_T->linear().col(2);
    if (!(segmentDistance(tip, back, other.a_T, other.b_T) - rod >= gap)) return true;
  }
  return false;
}

bool CellController::rodOverMoved(const Pose& T_B_T) const {
  if (moved_px_.data.empty()) return false;
  if (!T_B_T.matrix().allFinite()) return true;  // a pose that is not a number may meet anything
  // The rod from the cup back, as high as anything in the bin can be, projected into the last
  // image: over pixels that changed where nothing was picked (a few, not noise), it may meet
  // what moved there.
  const Pose T_C_B = moved_T_B_C_.inverse();
  const Eigen::Vector3d tip = T_B_T.translation(), back = -T_B_T.linear().col(2);
  const double top = std::isfinite(pile_top_z_) ? pile_top_z_ : tip.z();
  const double rod = cfg_.gripper.rod_radius_m + cfg_.gripper.clearance_m;
  const double fx = camera_model_.intrinsics().fx;
  constexpr int kMinPixels = 4;
  for (double s = 0; s <= cfg_.gripper.rod_length_m; s += 0.005) {
    const Eigen::Vector3d p = tip + s * back;
    if (s > 0 && p.z() > top + 0.01) break;
    const Eigen::Vector3d c = T_C_B * p;
    if (!(c.z() > 0)) continue;
    const auto uv = camera_model_.project(c);
    if (!uv) continue;
    const int r = std::max(1, static_cast<int>(fx * rod / c.z()));
    const int u0 = static_cast<int>(uv->x()), v0 = static_cast<int>(uv->y());
    int n = 0;
    for (int v = v0 - r; v <= v0 + r; ++v)
      for (int u = u0 - r; u <= u0 + r; ++u)
        if ((u - u0) * (u - u0) + (v - v0) * (v - v0) <= r * r && moved_px_.at(u, v) && ++n >= kMinPixels) return true;
  }
  return false;
}

void CellController::markChanged(const perception::Detection& d) {
  // The object's footprint across the sweep (bin y), with what it may have shadowed.
  const Eigen::Vector3d c = cfg_.bin.T_B_bin.pose().inverse() * d.centroid;
  const double reach = std::max(d.radius_m, 0.5 * d.length_m) + d.radius_m;
  changed_.add(c.y() - reach, c.y() + reach);
}

State CellController::acquireScan(const ScanSweep& sweep) {
  // The sweep cruises at the scan speed (the profile spacing the perception expects).
  const SweepPlanned plan{sweep.end, cfg_.scan.speed_mps, sweep.duration_s};
  const SweepLimits lim{cfg_.scanner.rate_hz, cfg_.scanner.timeout_ms, static_cast<double>(cfg_.controller.motion_timeout_s)};
  const SweepRecord rec = recordSweep(*dev_.robot, *dev_.scanner, wait_, plan, lim, stop_, profiles_, controls_.pause);
  if (rec.end == SweepEnd::Complete || rec.end == SweepEnd::ScannerFailed)  // the arm made the whole sweep
    stats_.time.floor_s += rsi::Trajectory::fastestDuration((sweep.end.translation() - sweep.start.translation()).norm(), 0.0,
                                                            cfg_.rsi.limits, cfg_.scan.speed_mps);
  switch (rec.end) {
    case SweepEnd::Complete:
    case SweepEnd::ScannerFailed: break;  // judged below: re-scanned
    case SweepEnd::Paused:
      // Held on its way: the cell pauses now (between steps), and the scan is made again
      // whole on resume (what changed since the last one was given to this sweep).
      spdlog::info("cell: {}", rec.reason);
      return State::Scan;
    case SweepEnd::NoScanner:
      ++stats_.scan_failures;
      stats_.fault = rec.reason;
      if (stats_.scan_failures > 3) return State::Fault;
      // A scanner that is reconnecting gets a moment (0.5, 1, 2 s) before the next try.
      spdlog::warn("cell: {}; trying again in {:.1f} s", rec.reason, 0.25 * static_cast<double>(1u << stats_.scan_failures));
      wait_.sleepMs(250.0 * static_cast<double>(1u << stats_.scan_failures));
      return State::Scan;
    default: stats_.fault = rec.reason; return State::Fault;
  }
  if (rec.end == SweepEnd::ScannerFailed) spdlog::warn("cell: {}", rec.reason);
  const std::string rejected = judgeSweep(rec, cfg_.scanner.rate_hz);
  if (!rejected.empty()) {
    ++stats_.scan_failures;
    spdlog::warn("cell: scan rejected ({} profiles, {} lost, {} failures: {}); re-scanning", rec.profiles, rec.lost,
                 rec.failures, rejected);
    if (stats_.scan_failures > 5) {
      stats_.fault = "the scanner keeps losing profiles";
      return State::Fault;
    }
    ++stats_.rescans;
    return State::Scan;
  }
  std::vector<perception::ProfileView> views;
  views.reserve(rec.profiles);
  for (std::size_t i = 0; i < rec.profiles; ++i) {
    const Profile& p = profiles_[i];
    views.push_back({p.stamp_ns, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
  }
  if (partial_.valid() && !complementary_) {
    perception::OrganizedCloud fresh;
    perception::ScanAssembler(cfg_.frames.T_E_L.pose()).assemble(views, rec.poses, fresh);
    const Pose T_B_bin = cfg_.bin.T_B_bin.pose();
    const Eigen::Vector3d dir = scan_geo_.direction;
    const double c0 = (T_B_bin * Eigen::Vector3d(0, partial_.y0, 0)).dot(dir), c1 = (T_B_bin * Eigen::Vector3d(0, partial_.y1, 0)).dot(dir);
    perception::replaceRows(cloud_, fresh, dir, std::min(c0, c1), std::max(c0, c1));
  } else {
    perception::ScanAssembler(cfg_.frames.T_E_L.pose()).assemble(views, rec.poses, cloud_);
    if (!partial_.valid() && !checkBin()) {  // the bin is located in whole scans only
      if (!controls_.pause) return State::Fault;
      // Held for the operator (the pause is set, as cellctl pause would): put the bin back
      // and resume; the resume scans afresh and locates the bin again.
      controls_.pause->store(true);
      forgetBin();
      paused_from_ = State::Scan;
      hold_reason_ = stats_.fault + " (held: put it back and resume, or stop)";
      stats_.fault.clear();
      return State::Paused;
    }
  }
  spdlog::debug("cell: scan: {:.3f} s to the sweep's start, {:.3f} s of sweep ({} profiles)", scan_way_s_,
                static_cast<double>(rec.end_ns - rec.start_ns) * 1e-9, rec.profiles);
  // The camera's view of this scan is taken once the scan is known to hold something (an empty
  // scan needs no image: the way to the view pose is saved at the end of every bin).
  have_view_ = false;
  view_pending_ = true;
  moved_px_ = {};  // the new scan knows where everything is
  unimaged_.clear();  // the new scan (and its view) see every change so far
  unimaged_picked_.clear();
  return State::Segment;
}

bool CellController::checkBin() {
  const BinCheckConfig& bc = cfg_.controller.bin_check;
  if (!bc.enabled) return true;
  const perception::BinLocation loc = perception::locateBin(cloud_, cfg_.bin);
  if (!loc.ok) {
    stats_.bin_moved_m = stats_.bin_moved_deg = -1;
    spdlog::info("cell: the bin is not located in this scan ({}); taken as configured", loc.reason);
    return true;
  }
  stats_.bin_moved_m = loc.moved_m;
  stats_.bin_moved_deg = loc.moved_deg;
  const Eigen::Vector3d t = loc.T_B_bin.translation();
  const KukaPose k = kukaFromPose(loc.T_B_bin);
  const std::string found = fmt::format("{:.1f} mm and {:.2f} deg from bin.T_B_bin (found at xyz_m [{:.4f}, {:.4f}, {:.4f}], "
                                        "abc_deg [{:.2f}, {:.2f}, {:.2f}], inner size [{:.4f}, {:.4f}] m)",
                                        loc.moved_m * 1e3, loc.moved_deg, t.x(), t.y(), t.z(), k.a_deg, k.b_deg, k.c_deg,
                                        loc.inner_size_m[0], loc.inner_size_m[1]);
  if (loc.moved_m > bc.hold_m || loc.moved_deg > bc.hold_deg) {
    stats_.fault = "the bin has moved: " + found + ", beyond controller.bin_check's hold limits; put it back or run "
                   "cell-calibrate bin";
    return false;
  }
  if (loc.moved_m > bc.warn_m || loc.moved_deg > bc.warn_deg) spdlog::warn("cell: the bin has moved: {}", found);
  else spdlog::debug("cell: the bin is in place: {}", found);
  return true;
}

void CellController::takeScanView() {
  view_pending_ = false;
  const int64_t t0 = wait_.nowNs();
  have_view_ = grabView(view_image_);
  view_s_ += static_cast<double>(wait_.nowNs() - t0) * 1e-9;
  spdlog::debug("cell: {:.3f} s to the view and its image", static_cast<double>(wait_.nowNs() - t0) * 1e-9);
  if (!have_view_) spdlog::warn("cell: no view image; top faces fall back to the laser patch");
  else if (obs_.on_view) obs_.on_view(view_image_, cameraPose());
}

perception::PerceptionInput CellController::perceptionInput() const {
  perception::PerceptionInput in;
  in.cloud = &cloud_;
  in.bin = &cfg_.bin;
  in.viewpoint = (cfg_.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
  if (have_view_) {
    in.image = {view_image_.width, view_image_.height, view_image_.data.data()};
    in.camera = &camera_model_;
    in.T_B_C = cameraPose();
  }
  if (have_scan_geo_) in.scan = &scan_geo_;
  return in;
}

State CellController::doSegment() {
  const auto t0 = std::chrono::steady_clock::now();
  perception_ = perception::segment(perceptionInput(), cfg_.perception);
  perception_ms_since_pick_ += msSince(t0);
  candidates_.clear();
  picked_since_scan_ = false;
  if (perception_.patches.empty()) {
    if (obs_.on_perception) obs_.on_perception(perception_);
    // Empty from this side: confirm from the other side before stopping, over the rows of the
    // floor this side did not see (the walls' blind zone); none unseen: nothing can hide.
    if (!complementary_) {
      const std::array<double, 2> unseen = unseenRows(cloud_, cfg_.bin);
      if (!(unseen[0] <= unseen[1])) {
        spdlog::info("cell: nothing in this scan, and it saw the whole floor: the bin is empty");
        stats_.bin_empty_seen = true;
        return State::Done;
      }
      complementary_ = true;
      unseen_ = {unseen[0] - kChangeMarginM, unseen[1] + kChangeMarginM};
      ++stats_.rescans;
      spdlog::info("cell: nothing in this scan: confirming the bin is empty with a sweep from the other side over "
                   "bin y {:.3f} .. {:.3f} m, which this side did not see",
                   unseen[0], unseen[1]);
      return State::Scan;
    }
    spdlog::info("cell: the sweep from the other side found nothing either: the bin is empty");
    complementary_ = false;
    stats_.bin_empty_seen = true;
    return State::Done;
  }
  complementary_ = false;
  if (view_pending_) takeScanView();
  return State::Fit;
}

State CellController::doFit() {
  const auto t0 = std::chrono::steady_clock::now();
  perception::fitPatches(perception_, perceptionInput(), cfg_.perception);
  perception_ms_since_pick_ += msSince(t0);
  // One flag per point of the cloud as fitted: the fits may add points to it (an open tube's
  // ring from the filtered points), which the disturbance check can remove too.
  point_alive_.assign(perception_.cloud.size(), 1);
  under_picked_.clear();
  if (obs_.on_perception) obs_.on_perception(perception_);
  const std::size_t first = candidates_.size();
  for (const auto& d : perception_.detections)
    candidates_.push_back({d, Candidate::Pending, 0, withHiddenEnds(d, cloud_.xyz, cfg_.bin, cfg_.controller.hidden_end_max_m)});
  // A bottle's neck goes out of the bin with its body.
  for (std::size_t i = first; i < candidates_.size(); ++i)
    for (std::size_t k = first; k < candidates_.size(); ++k)
      if (k != i) candidates_[i].held = withNeck(candidates_[i].held, candidates_[k].det, cfg_.perception.coaxial.neck_ratio);
  // Top first: the highest objects are the least occluded and block the others.
  std::stable_sort(candidates_.begin(), candidates_.end(),
                   [](const Candidate& a, const Candidate& b) { return a.det.centroid.z() > b.det.centroid.z(); });
  return State::Check;
}

std::vector<Eigen::Vector3f> CellController::livePoints() const {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(perception_.cloud.size());
  for (std::size_t i = 0; i < perception_.cloud.size(); ++i)
    if (point_alive_[i]) pts.push_back(perception_.cloud.xyz[i]);
  pts.insert(pts.end(), under_picked_.begin(), under_picked_.end());
  return pts;
}

CellController::Choice CellController::choose() {
  const std::vector<Eigen::Vector3f> pts = livePoints();
  pile_top_z_ = -std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3f& p : pts) pile_top_z_ = std::max(pile_top_z_, static_cast<double>(p.z()));
  Choice out;
  // What may have moved since the camera looked: what was picked or pressed on, and the
  // candidates beside those (a neighbour pushed or rolled away may now lie by a third object).
  std::vector<perception::Detection> moved = unimaged_;
  if (!unimaged_.empty())
    for (const Candidate& c : candidates_)
      if (c.status == Candidate::Pending && nearChange(c.det, nullptr, unimaged_)) moved.push_back(c.det);
  // The other objects as the scan fitted them, with the ends it did not see: every one not
  // picked (one the camera saw move, or pressed on, is still somewhere near where it was).
  std::vector<const perception::Detection*> bodies;
  for (const Candidate& c : candidates_)
    if (c.status != Candidate::Picked) bodies.push_back(&c.held);
  for (std::size_t i = 0; i < candidates_.size(); ++i) {
    Candidate& c = candidates_[i];
    if (c.status != Candidate::Pending) continue;
    if (!c.det.graspable) {
      c.status = Candidate::Skipped;
      spdlog::debug("cell: candidate {} ({}, r {:.1f} mm) not graspable: {} (extent {:.1f} x {:.1f} mm)", i, toString(c.det.kind),
                    c.det.radius_m * 1e3, c.det.refusal ? c.det.refusal : "no reason given", c.det.extent_along_m * 1e3,
                    c.det.extent_across_m * 1e3);
      continue;
    }
    RodHit why = RodHit::None;
    std::string reach_why;
    const auto a = findApproach(c.det, cfg_.bin, cfg_.gripper, cfg_.controller, pts, &why,
                                [&](const Pose& T) { return pickReachable(c.held, T, 0, reach_why); },
                                bodiesBeside(c.held, bodies));
    if (!a) {
      c.status = Candidate::Skipped;
      if (why == RodHit::Unreachable) {
        ++stats_.skipped_kinematics;
        spdlog::info("cell: candidate {} ({}, at {:.3f} {:.3f} {:.3f}) out of the arm's reach at every tilt: {}", i,
                     toString(c.det.kind), c.det.centroid.x(), c.det.centroid.y(), c.det.centroid.z(), reach_why);
      } else {
        ++stats_.skipped_unreachable;
        spdlog::debug("cell: candidate {} ({}, r {:.1f} mm, at {:.3f} {:.3f} {:.3f}, normal z {:.2f}) not approachable ({})",
                      i, toString(c.det.kind), c.det.radius_m * 1e3, c.det.centroid.x(), c.det.centroid.y(), c.det.centroid.z(),
                      c.det.approach_normal.z(), why == RodHit::Wall ? "wall" : "object");
      }
      continue;
    }
    if (rodOverMoved(a->T_B_T)) {
      c.status = Candidate::Touched;
      markChanged(c.det);
      ++stats_.disturbances_detected;
      spdlog::debug("cell: candidate {}: the last image saw something move where its rod would go; waiting for a scan", i);
      continue;
    }
    if (!unimaged_.empty() && nearChange(c.det, &a->T_B_T, moved)) {
      // Something was picked or pressed on beside it since the camera last looked: it may
      // have moved. One that nothing changed near is picked first; the look waits until none
      // is left, and then serves all the deferred ones at once.
      if (out.look < 0) out.look = static_cast<int>(i);
      continue;
    }
    out.pick = static_cast<int>(i);
    out.approach = *a;
    return out;
  }
  return out;
}

void CellController::planAhead(const Pose& place_flange) {
  // The next pick, chosen while the arm carries this one to the place: the bin's state is the
  // one after this pick (its bookkeeping is done before the motion), the arm as at the place.
  plan_from_ = place_flange;
  planned_.choice = choose();
  planned_.from = place_flange;
  planned_.valid = true;
  plan_from_.reset();
}

State CellController::doCheck() {
  Choice ch;
  if (planned_.valid) {
    ch = planned_.choice;
    planned_.valid = false;
    ++stats_.planned_during_place;
    // Made for the arm at the place: checked again from where it is (it may have been moved
    // while paused), else chosen afresh.
    Pose at;
    currentJoints(at);
    std::string why;
    if (ch.pick >= 0 && ((at.translation() - planned_.from.translation()).norm() > 1e-4 ||
                         !pickReachable(candidates_[static_cast<std::size_t>(ch.pick)].held, ch.approach.T_B_T, 0, why))) {
      spdlog::info("cell: the pick planned during the place is not reachable from here ({}); choosing again", why);
      --stats_.planned_during_place;
      ch = choose();
    }
  } else {
    ch = choose();
  }
  if (ch.pick >= 0) {
    if (!unimaged_.empty()) ++stats_.isolated_picks;  // nothing changed near it: no look needed
    current_ = ch.pick;
    approach_ = ch.approach;
    return State::Pick;
  }
  if (ch.look >= 0) {
    // Look first, then choose again; without a camera, scan again.
    if (have_view_) return State::DisturbanceCheck;
    spdlog::info("cell: no view image to check candidate {} beside the last pick; re-scanning", ch.look);
    ++stats_.rescans;
    return State::Scan;
  }
  // Nothing left from this scan.
  if (!picked_since_scan_) {
    if (++scans_without_pick_ >= cfg_.controller.max_scans_without_pick) {
      spdlog::warn("cell: {} fresh scans found nothing pickable; stopping", scans_without_pick_);
      return State::Done;
    }
    // What one view could not resolve (a wall's shadow, a poor fit) the other view may: the
    // next sweep looks from the other side.
    complementary_ = !last_sweep_complementary_;
  } else {
    scans_without_pick_ = 0;
  }
  if (spdlog::should_log(spdlog::level::debug)) {
    int n[5] = {0, 0, 0, 0, 0};
    for (const Candidate& c : candidates_) ++n[c.status];
    spdlog::debug("cell: nothing left to pick from this scan ({} picked, {} skipped, {} waiting for a scan, {} failed)",
                  n[Candidate::Picked], n[Candidate::Skipped], n[Candidate::Touched], n[Candidate::Failed]);
  }
  ++stats_.rescans;
  return State::Scan;
}

std::array<Pose, 3> CellController::pickPoses(const Pose& contact, int attempt) const {
  const Eigen::Vector3d z = contact.linear().col(2);  // into the surface
  Pose target = contact;
  if (attempt > 0) target.translation() += retryOffset(contact, attempt);
  // The cup is round: of the turns about its axis, the one nearest the place pose's (the
  // least turn there and back; an axis estimate's sign would otherwise cost up to 180 deg).
  const Eigen::Matrix3d ref = (cfg_.controller.place_pose.pose() * T_E_T_).linear();
  target.linear() = Eigen::Quaterniond::FromTwoVectors(ref.col(2), z).toRotationMatrix() * ref;
  Pose press = target;
  press.translation() += cfg_.controller.press_depth_m * z;
  Pose above = target;
  above.translation() -= (cfg_.controller.approach_distance_m + kBlendLeadM) * z;
  // The safe pose up the approach's own line where the rod's length covers the way down it
  // (the safe pose, the approach pose and the press are then one straight line, no corner);
  // else straight above the approach pose. Its height is the flange's (controller.safe_height_m
  // over the floor) with the cup hanging the tool's length below it.
  const double safe_z =
      cfg_.bin.T_B_bin.pose().translation().z() + cfg_.controller.safe_height_m - T_E_T_.translation().norm();
  const double max_along = cfg_.gripper.rod_length_m - cfg_.controller.approach_distance_m - kBlendLeadM;
  const Pose safe = safePoseOver(above, safe_z, kBlendLeadM, max_along, cfg_.bin, cfg_.gripper);
  return {safe, above, press};
}

Eigen::Vector3d CellController::retryOffset(const Pose& contact, int attempt) const {
  if (cfg_.controller.retry_mode == RetryMode::Grid && !retry_grid_.empty())
    return retry_grid_[static_cast<std::size_t>(attempt - 1) % retry_grid_.size()];
  // Fixed steps: deeper first (an estimate that is too high is the usual miss), then offsets
  // in the tangent plane.
  const Eigen::Vector3d z = contact.linear().col(2);
  const Eigen::Vector3d side = contact.linear().col(0);
  const Eigen::Vector3d side2 = contact.linear().col(1);
  static const double kOffsets[][3] = {{0, 0, 1}, {1, 0, 1}, {-1, 0, 1}, {0, 1, 1}, {0, -1, 1}, {0, 0, 2}};
  const auto& o = kOffsets[(attempt - 1) % 6];
  return cfg_.controller.retry_offset_m * (o[0] * side + o[1] * side2 + o[2] * z);
}

rsi::Joints CellController::currentJoints(Pose& flange) const {
  const RobotState s = dev_.robot->state();
  flange = plan_from_ ? *plan_from_ : s.commanded;  // planning ahead: as the arm will be
  if (s.axis_mode && s.ready && !plan_from_) return s.joints_commanded;
  if (known_joints_.valid && (flange.translation() - known_joints_.flange.translation()).norm() < 5e-4 &&
      Eigen::AngleAxisd(flange.linear().transpose() * known_joints_.flange.linear()).angle() < deg2rad(0.05))
    return known_joints_.q;
  const rsi::Kinematics& k = dev_.robot->kinematics();
  rsi::Joints q = k.config().reference_deg;
  rsi::Joints out{};
  if (k.inverse(flange, q, out) == rsi::IkStatus::Ok) q = out;
  return q;
}

std::vector<Pose> CellController::placePath(const perception::Detection& det, const Pose& contact, int attempt,
                                           std::string& why) const {
  const auto [safe0, above0, press] = pickPoses(contact, attempt);
  const HeldPart held = heldPart(det, press, cfg_.bin, cfg_.gripper.clearance_m, cfg_.controller.standing_body_radius_m);
  // Out of the pile along the approach; straight up where that would bring the part closer to
  // a wall than it lay (a tilted cup beside a wall); neither: the pick is not made.
  Pose above = above0, safe = safe0;
  const double lay = std::min(0.0, wallClearance(press, cfg_.bin, cfg_.gripper, &held)) - 1e-4;
  if (minWallClearance(press, {above, safe}, cfg_.bin, cfg_.gripper, &held, 0.003) < lay) {
    above = press;
    above.translation().z() += cfg_.controller.approach_distance_m + kBlendLeadM;
    safe = above;
    safe.translation().z() = std::max(above.translation().z(), safe0.translation().z());
    if (minWallClearance(press, {above, safe}, cfg_.bin, cfg_.gripper, &held, 0.003) < lay) {
      why = "the held part would touch a bin wall on its way out of the pile";
      return {};
    }
  }
  const Pose place = cfg_.controller.place_pose.pose() * T_E_T_;  // the cup at the place
  std::vector<Pose> way;
  if (!overTheWall(safe, place, &held, way)) {
    why = "the held part cannot clear the bin's walls below the workspace's top";
    return {};
  }
  std::vector<Pose> flange = {above * T_T_E_, safe * T_T_E_};
  for (const Pose& w : way) flange.push_back(w * T_T_E_);
  flange.push_back(place * T_T_E_);
  return flange;
}

double CellController::lowestOnWay(const Pose& T_B_T, const HeldPart* held) const {
  return held ? lowestPoint(T_B_T, *held) : T_B_T.translation().z() - cfg_.gripper.rod_radius_m - cfg_.gripper.clearance_m;
}

bool CellController::overTheWall(const Pose& from, const Pose& to, const HeldPart* held, std::vector<Pose>& way) const {
  way.clear();
  if (firstWallHit(from, {to}, cfg_.bin, cfg_.gripper, held, 0.005) < 0) return true;
  // Up until the lowest point (the held part's, else the rod's at the cup) is over the rim,
  // across at one height, down. The rise is straight up from where the arm is, which cannot
  // cross a wall; from its top on the way is checked, and where the cup's turn on the way
  // across still brings something into a wall, it goes higher.
  const double rim = cfg_.bin.T_B_bin.pose().translation().z() + cfg_.bin.wall_height_m + cfg_.controller.transit_clearance_m;
  auto lowest = [&](const Pose& P) { return lowestOnWay(P, held); };
  if (tentWay(from, to, held, rim, way)) return true;
  Pose up = from, over = to;
  up.translation().z() += std::max(0.0, rim - lowest(from));
  over.translation().z() += std::max(0.0, rim - lowest(to));
  const double level = std::max(up.translation().z(), over.translation().z());
  up.translation().z() = over.translation().z() = level;
  const double top = cfg_.rsi.workspace_max_m[2];
  const Eigen::Quaterniond q_from(from.linear()), q_to(to.linear());
  for (int i = 0; i < 20; ++i) {
    std::vector<Pose> w, rest;  // the waypoints; the way on from the rise's top
    if (up.translation().z() > from.translation().z() + 1e-6) w.push_back(up);
    if (over.translation().z() > to.translation().z() + 1e-6) {
      w.push_back(over);
      rest.push_back(over);
    }
    rest.push_back(to);
    // The cup turns along the whole way, in proportion to the distance (a turn left to the
    // way across would take longer than the way itself), where that keeps clear of the walls
    // all along; else it turns on the way across only.
    std::vector<Pose> turned = w;
    {
      std::vector<Pose> pts = {from};
      pts.insert(pts.end(), w.begin(), w.end());
      pts.push_back(to);
      std::vector<double> at(pts.size(), 0.0);
      for (std::size_t k = 1; k < pts.size(); ++k) at[k] = at[k - 1] + (pts[k].translation() - pts[k - 1].translation()).norm();
      for (std::size_t k = 0; k < turned.size() && at.back() > 1e-9; ++k)
        turned[k].linear() = q_from.slerp(at[k + 1] / at.back(), q_to).toRotationMatrix();
      std::vector<Pose> all = turned;
      all.push_back(to);
      if (!turned.empty() && firstWallHit(from, all, cfg_.bin, cfg_.gripper, held, 0.005) < 0) {
        way = turned;
        return true;
      }
    }
    if (wallClearance(up, cfg_.bin, cfg_.gripper, held) >= 0 && firstWallHit(up, rest, cfg_.bin, cfg_.gripper, held, 0.005) < 0) {
      way = w;
      return true;
    }
    if ((up * T_T_E_).translation().z() + 0.03 > top) break;
    up.translation().z() += 0.03;
    over.translation().z() += 0.03;
  }
  return false;
}

bool CellController::tentWay(const Pose& from, const Pose& to, const HeldPart* held, double rim, std::vector<Pose>& way) const {
  // The short way: up only until the part (else the rod) is over the pile's top (where it is
  // over the bin), then straight up to the wall where the straight line crosses it, level over
  // it, and straight on to above the target and down. The corners there are rounded by the
  // blend: the way goes higher until each corner's chord (the lowest the rounded path can
  // come) is clear too.
  Eigen::Vector3d cross;
  if (!wallCrossing(from.translation(), to.translation(), cfg_.bin, cross)) return false;
  auto lowest = [&](const Pose& P) { return lowestOnWay(P, held); };
  const double pile_top = std::isfinite(pile_top_z_) ? pile_top_z_ : rim;
  const double pile = pile_top + cfg_.controller.transit_clearance_m;
  const double level = std::max(rim, pile);
  // Raised where below the pile's top (then to the transit clearance above it); a part that
  // is above it already rises on the straight way.
  const Pose T_bin_B = cfg_.bin.T_B_bin.pose().inverse();
  auto overBin = [&](const Pose& P) {
    const Eigen::Vector3d q = T_bin_B * P.translation();
    return std::abs(q.x()) < 0.5 * cfg_.bin.inner_size_m[0] && std::abs(q.y()) < 0.5 * cfg_.bin.inner_size_m[1];
  };
  Pose a = from, b = to;
  if (overBin(from) && lowest(from) < pile_top) a.translation().z() += pile - lowest(from);
  if (overBin(to) && lowest(to) < pile_top) b.translation().z() += pile - lowest(to);
  const Eigen::Quaterniond q_from(from.linear()), q_to(to.linear());
  const double top = cfg_.rsi.workspace_max_m[2];
  constexpr double kCornerReachM = 0.15;  // how far a corner's blend reaches into its segments at full speed
  // The top runs level across the wall, from the part's half length before it to as far
  // beyond: the part starts down only when it is past the wall.
  const Eigen::Vector3d across(to.translation().x() - from.translation().x(), to.translation().y() - from.translation().y(), 0);
  if (!(across.norm() > 1e-6)) return false;
  const Eigen::Vector3d dir = across.normalized();
  // (The rod alone: one point over the wall, the corner's chord is checked.)
  const double reach = held ? 0.5 * (held->a_T - held->b_T).norm() + held->radius + cfg_.controller.transit_clearance_m : 0.0;
  const Eigen::Vector3d c_xy(cross.x(), cross.y(), 0), f_xy(from.translation().x(), from.translation().y(), 0),
      t_xy(to.translation().x(), to.translation().y(), 0);
  const double before = std::min(reach, 0.9 * (c_xy - f_xy).norm()), beyond = std::min(reach, 0.9 * (t_xy - c_xy).norm());
  for (int k = 0; k < 6; ++k) {
    Pose s1 = Pose::Identity(), s2 = Pose::Identity();
    s1.translation() = cross - before * dir;
    s2.translation() = cross + beyond * dir;
    // The turn in proportion to the distance; the top's height follows from its turn.
    for (int pass = 0; pass < 2; ++pass) {
      const std::array<const Pose*, 6> pts = {&from, &a, &s1, &s2, &b, &to};
      std::array<double, 6> at{};
      for (std::size_t n = 1; n < pts.size(); ++n) at[n] = at[n - 1] + (pts[n]->translation() - pts[n - 1]->translation()).norm();
      if (!(at.back() > 1e-9)) return false;
      // (The rise and the descent at the ends do not turn: they go on in the lines of the
      // moves before and after them, and merge with them.)
      const double turn0 = at[1], turn1 = at[4], span = turn1 - turn0;
      auto f = [&](double x) { return span > 1e-9 ? std::clamp((x - turn0) / span, 0.0, 1.0) : 0.5; };
      a.linear() = from.linear();
      s1.linear() = q_from.slerp(f(at[2]), q_to).toRotationMatrix();
      s2.linear() = q_from.slerp(f(at[3]), q_to).toRotationMatrix();
      b.linear() = to.linear();
      // Never below where the way starts: down to the top and level from there would turn back
      // on the rise (a corner of nearly 180 deg); level from the start is one corner fewer.
      const double z = std::max({s1.translation().z() + level - lowest(s1), s2.translation().z() + level - lowest(s2),
                                 a.translation().z()}) + 0.03 * k;
      s1.translation().z() = s2.translation().z() = z;
    }
    if ((s1 * T_T_E_).translation().z() > top || (s2 * T_T_E_).translation().z() > top) return false;
    std::vector<Pose> w;
    if (a.translation().z() > from.translation().z() + 1e-6) w.push_back(a);
    const Pose into = w.empty() ? from : w.back();  // a copy: w grows below
    w.push_back(s1);
    w.push_back(s2);
    const bool b_up = b.translation().z() > to.translation().z() + 1e-6;
    if (b_up) w.push_back(b);
    const Pose& out = b_up ? b : to;
    auto on = [](const Pose& p, const Pose& q, double dist) {  // dist along p -> q, at most half way
      const double len = (q.translation() - p.translation()).norm();
      return interpolate(p, q, len > 1e-9 ? std::min(0.5, dist / len) : 0.0);
    };
    std::vector<Pose> all = w;
    all.push_back(to);
    if (firstWallHit(from, all, cfg_.bin, cfg_.gripper, held, 0.005) >= 0) continue;
    if (firstWallHit(on(s1, into, kCornerReachM), {on(s1, s2, kCornerReachM)}, cfg_.bin, cfg_.gripper, held, 0.005) >= 0) continue;
    if (firstWallHit(on(s2, s1, kCornerReachM), {on(s2, out, kCornerReachM)}, cfg_.bin, cfg_.gripper, held, 0.005) >= 0) continue;
    way = w;
    return true;
  }
  return false;
}

bool CellController::pickReachable(const perception::Detection& det, const Pose& contact, int attempt, std::string& why) const {
  const auto [safe, above, press] = pickPoses(contact, attempt);
  const std::vector<Pose> place = placePath(det, contact, attempt, why);
  if (place.empty()) return false;
  Pose from;
  const rsi::Joints q = currentJoints(from);
  std::vector<Pose> way;
  if (!overTheWall(from * T_E_T_, safe, nullptr, way)) {
    why = "no way into the bin over its walls below the workspace's top";
    return false;
  }
  std::vector<Pose> path;
  std::vector<const char*> names;
  for (const Pose& w : way) {
    path.push_back(w * T_T_E_);
    names.push_back("over the wall");
  }
  for (const Pose& w : {safe, above, press}) path.push_back(w * T_T_E_);
  for (const char* n : {"safe", "approach", "press"}) names.push_back(n);
  for (std::size_t i = 0; i < place.size(); ++i) {
    path.push_back(place[i]);
    names.push_back(i == 0 ? "lift" : i == 1 ? "retreat" : i + 1 == place.size() ? "place" : "on the way to the place");
  }
  // The way down into the bin: the rod clear of the walls (the contact itself was checked
  // with the approach).
  if (firstWallHit(safe, {above}, cfg_.bin, cfg_.gripper, nullptr, 0.005, &why) >= 0) return false;
  const ReachCheck r = checkReach(dev_.robot->kinematics(), from, q, path);
  if (!r.ok) why = r.reason() + " (" + names[static_cast<std::size_t>(std::clamp(r.waypoint, 0, static_cast<int>(names.size()) - 1))] + ")";
  return r.ok;
}

bool CellController::pickAttempt(const Pose& contact, int attempt, bool& ok) {
  const auto [safe, above, press] = pickPoses(contact, attempt);
  ++stats_.pick_attempts;
  // A retry's whole time is the retry's (not motion or vacuum of the pick).
  struct Retry {
    CellController& c;
    bool on;
    int64_t t0;
    ~Retry() {
      if (!on) return;
      c.stats_.time.retries_s += static_cast<double>(c.wait_.nowNs() - t0) * 1e-9;
      c.in_retry_ = false;
    }
  } retry{*this, attempt > 0, wait_.nowNs()};
  if (attempt > 0) in_retry_ = true;
  // Down through the safe pose and the approach pose without stopping; the last stretch to
  // the press is straight (only the approach pose's lead may be rounded).
  Pose from;
  currentJoints(from);
  std::vector<Pose> in;
  if (!overTheWall(from * T_E_T_, safe, nullptr, in)) {
    stats_.fault = "no way into the bin over its walls";
    ok = false;
    return false;
  }
  rsi::SegmentOptions pass;
  pass.via = true;
  std::vector<rsi::SegmentOptions> legs(in.size(), pass);
  for (const Pose& p : {safe, above, press}) in.push_back(p);
  legs.push_back(pass);
  legs.push_back(pass);  // through the approach pose: only its lead may round, ...
  rsi::SegmentOptions down;
  down.straight_tail_m = straightPart();  // ... the descent onto the part is straight
  legs.push_back(down);
  ok = moveTool(in, legs);
  if (!ok) return false;
  setVacuum(true);
  const bool held = waitVacuum(true, cfg_.gripper.vacuum_confirm_ms);
  if (held) return true;  // the way out to the place is the Place state's, in one motion
  setVacuum(false);
  std::vector<rsi::SegmentOptions> out(2);
  out[0].via = true;
  out[0].straight_head_m = straightPart();
  ok = moveTool({above, safe}, out);
  return false;
}

bool CellController::inLine(const Pose& a, const Pose& b, const Pose& c) {
  const Eigen::Vector3d u = b.translation() - a.translation(), v = c.translation() - b.translation();
  if (u.norm() < 1e-6 || v.norm() < 1e-6) return true;
  const bool same_turn = Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() < 1e-6 &&
                         Eigen::AngleAxisd(b.linear().transpose() * c.linear()).angle() < 1e-6;
  return same_turn && u.normalized().dot(v.normalized()) > std::cos(deg2rad(1.0));
}

State CellController::doPick() {
  Candidate& c = candidates_[static_cast<std::size_t>(current_)];
  pick_started_ns_ = wait_.nowNs();
  const Pose contact = approach_.T_B_T;
  retry_grid_.clear();
  if (c.det.has_uncertainty) {
    const auto& uc = cfg_.perception.uncertainty;
    const auto ell = perception::confidenceEllipsoid(contact.translation(), c.det.centroid_cov, uc.level);
    retry_grid_ = perception::correctionGrid(ell, c.det.centroid_cov, uc.grid_step_m, uc.grid_max_points);
  }
  spdlog::debug("cell: picking candidate {} ({}, r {:.1f} mm, length {:.0f} mm, centroid {:.4f} {:.4f} {:.4f}, axis {:.3f} "
                "{:.3f} {:.3f}, contact {:.4f} {:.4f} {:.4f}, {} inliers)",
                current_, toString(c.det.kind), c.det.radius_m * 1e3, c.det.length_m * 1e3, c.det.centroid.x(), c.det.centroid.y(),
                c.det.centroid.z(), c.det.axis.x(), c.det.axis.y(), c.det.axis.z(), contact.translation().x(),
                contact.translation().y(), contact.translation().z(), c.det.inliers);
  bool held = false;
  int attempt = 0;
  for (; attempt <= cfg_.controller.max_retries && !held; ++attempt) {
    std::string why_not;
    if (attempt > 0 && !pickReachable(c.held, contact, attempt, why_not)) {
      spdlog::info("cell: retry {} of candidate {} skipped, out of reach: {}", attempt, current_, why_not);
      continue;
    }
    bool ok = true;
    held = pickAttempt(contact, attempt, ok);
    if (!ok) return State::Fault;
    if (!held) {
      ++stats_.failed_picks;
      spdlog::info("cell: pick attempt {} of candidate {} failed (no vacuum)", attempt + 1, current_);
    }
  }
  c.attempts = attempt;
  if (!held) {
    c.status = Candidate::Failed;
    markChanged(c.det);  // pressed on, perhaps moved
    unimaged_.push_back(c.det);
    PickRecord rec;
    rec.det = &c.det;
    rec.attempts = attempt;
    rec.tilt_deg = approach_.tilt_deg;
    rec.uncertainty_level = cfg_.perception.uncertainty.level;
    rec.t_ns = wait_.nowNs();
    journalPick(journalLine(rec), false);
    return State::Check;
  }
  held_offset_ = attempt > 1 ? retryOffset(contact, attempt - 1) : Eigen::Vector3d::Zero();
  held_attempt_ = attempt - 1;
  c.status = Candidate::Picked;
  return State::Place;
}

State CellController::doPlace() {
  const Candidate& c = candidates_[static_cast<std::size_t>(current_)];
  // From the press: back out along the approach, up until the part clears the rim, across,
  // down to the place (checked with the pick), in one motion that stops only at the place.
  std::string why;
  const std::vector<Pose> way = placePath(c.held, approach_.T_B_T, held_attempt_, why);
  if (way.empty()) {
    stats_.fault = "no way to the place clear of the walls: " + why;
    return State::Fault;
  }
  const Pose press = pickPoses(approach_.T_B_T, held_attempt_)[2];
  rsi::SegmentOptions pass;
  pass.via = true;
  std::vector<rsi::SegmentOptions> legs(way.size(), pass);
  // The lift from the press stays straight for the approach distance; only its lead may round.
  legs[0].straight_head_m = straightPart();
  legs.back().via = false;
  const HeldPart held = heldPart(c.held, press, cfg_.bin, cfg_.gripper.clearance_m, cfg_.controller.standing_body_radius_m);
  // The part leaves the bin with this motion: the bin's state after it is known now, and the
  // next pick is chosen on it while the arm moves.
  picked_since_scan_ = true;
  markChanged(c.det);
  unimaged_.push_back(c.det);
  unimaged_picked_.push_back(c.held);
  plan_during_motion_ = cfg_.controller.plan_during_place;
  plan_target_ = way.back();
  const bool moved = move(way, legs, &held);
  plan_during_motion_ = false;
  if (!moved) {
    planned_.valid = false;
    return State::Fault;
  }
  setVacuum(false);
  waitVacuum(false, cfg_.gripper.vacuum_confirm_ms);
  ++stats_.picked;
  // Counted with the pick, once the part is placed (a run stopped during the place has not
  // picked it: the summary agrees with the journal and the telemetry).
  if (c.attempts == 1) ++stats_.first_attempt_success;
  else ++stats_.picks_with_retry;
  stats_.perception_ms_between_picks.push_back(perception_ms_since_pick_);
  perception_ms_since_pick_ = 0;
  PickRecord rec;
  rec.success = true;
  rec.pick = journal_.nextPick();
  rec.det = &c.det;
  rec.attempts = c.attempts;
  rec.tilt_deg = approach_.tilt_deg;
  rec.contact = approach_.T_B_T;
  rec.pick_s = static_cast<double>(wait_.nowNs() - pick_started_ns_) * 1e-9;
  rec.success_offset_m = held_offset_;
  rec.uncertainty_level = cfg_.perception.uncertainty.level;
  rec.t_ns = wait_.nowNs();
  // The journal line is on disk before the next pick starts.
  journalPick(journalLine(rec), true);
  // The next pick (chosen during the motion) decides whether the camera must look first (Check).
  return State::Check;
}

void CellController::journalPick(const std::string& line, bool success) {
  if (!journal_.append(line, success)) {
    // The part is placed (or the attempt is over) but the record is not on disk: the robot
    // holds where it is, the record stays in memory, and the write is retried each second
    // until it succeeds (a full disk freed, a remounted filesystem) or a stop is requested.
    ++stats_.journal_write_errors;
    spdlog::error("cell: journal write failed ({}); holding the robot until the record is written", journal_.lastError());
    dev_.robot->hold();
    while (!journal_.flushPending()) {
      if (stopRequested()) {
        spdlog::error("cell: stopping with {} journal record(s) not written: {}", journal_.pendingCount(),
                      journal_.pendingText());
        break;
      }
      wait_.sleepMs(1000);
    }
    if (journal_.pendingCount() == 0) spdlog::info("cell: journal written again");
  }
  if (obs_.on_pick) obs_.on_pick(line, success);
}

State CellController::doDisturbance() {
  Image now;
  if (!have_view_ || !grabView(now)) {
    spdlog::warn("cell: no image for the disturbance check; re-scanning");
    ++stats_.rescans;
    return State::Scan;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const perception::ImageView before{view_image_.width, view_image_.height, view_image_.data.data()};
  const perception::ImageView after{now.width, now.height, now.data.data()};
  perception::Mask mask = perception::changedPixels(before, after, cfg_.perception.disturbance);
  const Pose T_B_C = cameraPose();
  if (point_alive_.size() != perception_.cloud.size()) {  // one flag per point, or nothing is removed
    stats_.fault = fmt::format("internal: {} point flags for a cloud of {} points at the disturbance check",
                               point_alive_.size(), perception_.cloud.size());
    return State::Fault;
  }
  // A candidate whose rod would pass over what moved waits for the next scan (the cloud does
  // not know where it went); so do the patches that lost points.
  const double floor_z = cfg_.bin.T_B_bin.pose().translation().z();
  PickedAreaJudgement j = judgePickedAreas(mask, perception_.cloud, perception_.patches, point_alive_, unimaged_picked_,
                                           camera_model_, T_B_C, floor_z, kPickedMarginM, kWithPartM,
                                           cfg_.perception.disturbance);
  moved_px_ = std::move(j.moved);
  moved_T_B_C_ = T_B_C;
  for (std::size_t i = 0; i < j.gone.size(); ++i)
    if (j.gone[i]) point_alive_[i] = 0;
  under_picked_.insert(under_picked_.end(), j.under_picked.begin(), j.under_picked.end());
  unimaged_.clear();
  auto among = [](const std::vector<int>& v, int p) { return std::find(v.begin(), v.end(), p) != v.end(); };
  for (auto& c : candidates_) {
    if (c.status != Candidate::Pending) continue;
    const bool piece = among(j.with_part_patches, c.det.patch);
    const char* why = among(j.touched_patches, c.det.patch)                       ? "seen to move"
                      : piece                                                     ? "went with a picked part"
                      : restedOnPicked(c.held, unimaged_picked_, floor_z, kRestGapM) ? "lay on a picked part"
                                                                                  : nullptr;
    if (why) {
      spdlog::debug("cell: candidate {} ({}, r {:.1f} mm, at {:.3f} {:.3f} {:.3f}) {}; waiting for a scan",
                    static_cast<int>(&c - candidates_.data()), toString(c.det.kind), c.det.radius_m * 1e3, c.det.centroid.x(),
                    c.det.centroid.y(), c.det.centroid.z(), why);
      c.status = Candidate::Touched;
      markChanged(c.det);
      if (!piece) ++stats_.disturbances_detected;  // moved, or may have: not a piece of what was picked
    }
  }
  unimaged_picked_.clear();
  view_image_ = std::move(now);
  perception_ms_since_pick_ += msSince(t0);
  if (obs_.on_view) obs_.on_view(view_image_, T_B_C);
  return State::Check;
}

}  // namespace cell
