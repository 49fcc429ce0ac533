#include "controller/cell_controller.h"

#include "controller/reachability.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>
#include <thread>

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
    case State::Check: return to == State::Pick || to == State::Scan || to == State::Done;
    case State::Pick: return to == State::Place || to == State::Check;
    case State::Place: return to == State::DisturbanceCheck;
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
nlohmann::json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The estimate's covariance and its confidence ellipsoid, for the journal.
nlohmann::json uncertaintyJson(const perception::Detection& d, double level) {
  if (!d.has_uncertainty) return nullptr;
  const auto e = perception::confidenceEllipsoid(d.centroid, d.centroid_cov, level);
  nlohmann::json cov = nlohmann::json::array(), axes = nlohmann::json::array();
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      cov.push_back(d.centroid_cov(r, k));
      axes.push_back(e.axes(k, r));  // rows: the unit axes
    }
  return {{"centroid_cov_m2", cov},
          {"level", level},
          {"semi_axes_mm", {e.semi_axes_m[0] * 1e3, e.semi_axes_m[1] * 1e3, e.semi_axes_m[2] * 1e3}},
          {"axes", axes}};
}
}  // namespace

CellController::CellController(const CellConfig& cfg, CellDevices dev, Journal& journal, CellObserver obs)
    : cfg_(cfg), dev_(dev), journal_(journal), obs_(std::move(obs)), camera_model_(cfg.camera.intrinsics.k) {
  T_E_T_ = cfg.frames.T_E_T.pose();
  T_T_E_ = T_E_T_.inverse();
}

void CellController::transition(State to, const std::string& why) {
  if (!transitionAllowed(state_, to)) {
    const std::string msg = std::string("illegal transition ") + toString(state_) + " -> " + toString(to);
    spdlog::error("cell: {}", msg);
    stats_.fault = msg;
    to = State::Fault;
  }
  spdlog::info("cell: {} -> {}{}{}", toString(state_), toString(to), why.empty() ? "" : ": ", why);
  if (obs_.on_transition) obs_.on_transition(state_, to, why);
  ++stats_.transitions;
  state_ = to;
}

void CellController::sleepMs(double ms) const {
  const_cast<CellController*>(this)->beat();
  dev_.clock->sleepUntilNs(dev_.clock->nowNs() + static_cast<int64_t>(ms * 1e6));
}

State CellController::step() {
  beat();
  try {
    State next = state_;
    std::string why;
    switch (state_) {
      case State::Init: next = doInit(); break;
      case State::WaitRobot: next = doWaitRobot(); break;
      case State::Scan: next = doScan(); break;
      case State::Segment: next = doSegment(); break;
      case State::Fit: next = State::Check; break;  // fitting runs inside the pipeline (Segment)
      case State::Check: next = doCheck(); break;
      case State::Pick: next = doPick(); break;
      case State::Place: next = doPlace(); break;
      case State::DisturbanceCheck: next = doDisturbance(); break;
      case State::Done:
      case State::Fault:
      case State::Paused: return state_;
    }
    if (next != state_ || state_ == State::Scan) transition(next, next == State::Fault ? stats_.fault : "");
  } catch (const std::exception& e) {
    stats_.fault = std::string("exception: ") + e.what();
    transition(State::Fault, stats_.fault);
  }
  if (state_ == State::Fault) dev_.robot->hold();
  return state_;
}

State CellController::run(const std::atomic<bool>& stop, const std::atomic<bool>* pause) {
  stop_ = &stop;
  while (state_ != State::Done && state_ != State::Fault) {
    if (stop.load()) {
      spdlog::info("cell: stop requested in {}", toString(state_));
      stats_.fault = "stopped by request";
      transition(State::Fault, stats_.fault);
      break;
    }
    if (pause && pause->load()) {
      // Pause between steps: a motion in progress finishes first, the robot holds.
      if (state_ != State::Paused) {
        paused_from_ = state_;
        transition(State::Paused, "pause requested");
      }
      beat();
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    if (state_ == State::Paused) transition(paused_from_, "resumed");
    step();
  }
  holdAndStop(2000);
  return state_;
}

void CellController::holdAndStop(int timeout_ms) {
  dev_.robot->hold();
  dev_.robot->requestStop();
  // The arm ramps to rest within its limits, then Stop=1 goes out; the RSI thread keeps
  // answering until the robot has seen it and gone silent. Waiting on the cell clock lets the
  // robot's cycles run in lockstep (and a clock that no longer moves gives up in real time).
  const int64_t until = dev_.clock->nowNs() + static_cast<int64_t>(timeout_ms) * 1'000'000;
  const auto t0 = std::chrono::steady_clock::now();
  while (dev_.robot->state().link_up && dev_.clock->nowNs() < until && msSince(t0) < timeout_ms + 2000.0) sleepMs(2);
}

void CellController::haltMotion() {
  dev_.robot->hold();
  const int64_t until = dev_.clock->nowNs() + 2'000'000'000;
  const auto t0 = std::chrono::steady_clock::now();
  sleepMs(2);  // the hold is taken at the next cycle
  while (dev_.clock->nowNs() < until && msSince(t0) < 4000.0) {
    const auto s = dev_.robot->state();
    if (!s.link_up || !s.ramping) return;
    sleepMs(2);
  }
}

bool CellController::move(const std::vector<Pose>& targets) {
  const uint64_t id = dev_.robot->sendTrajectory(targets.data(), static_cast<int>(targets.size()));
  if (id == 0) {
    stats_.fault = "the robot refused the motion: " + dev_.robot->lastRefusal();
    return false;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t v0 = dev_.clock->nowNs();
  const uint64_t session = dev_.robot->state().session;
  while (true) {
    const auto s = dev_.robot->state();
    // A robot that went silent and came back between two looks has started a new RSI session
    // (the endpoint dropped the trajectory and latched a new start pose): a lost link too.
    if (!s.link_up || s.session != session) {
      stats_.fault = s.link_up ? "robot link lost during motion (the robot went silent and came back)"
                               : "robot link lost during motion";
      return false;
    }
    if (s.trajectory_id == id && s.trajectory_failed) {
      // Refused by the endpoint or ended short of its target (a limit, bad values from the
      // robot, a hold): never reported as reached.
      stats_.fault = std::string("motion failed: ") + rsi::describe(s.failure);
      return false;
    }
    if (s.trajectory_id == id && s.trajectory_done) {
      // Wait until the arm has followed (its own speed limit may lag the command).
      double d2 = 0;
      for (int i = 0; i < 3; ++i) d2 += std::pow(s.actual[static_cast<std::size_t>(i)] - s.commanded[static_cast<std::size_t>(i)], 2);
      if (d2 < 0.05 * 0.05) return true;
    }
    if (stop_ && stop_->load()) {
      stats_.fault = "stopped during motion";
      return false;
    }
    if (msSince(t0) > cfg_.controller.motion_timeout_s * 1000.0 ||
        dev_.clock->nowNs() - v0 > static_cast<int64_t>(cfg_.controller.motion_timeout_s) * 1'000'000'000) {
      stats_.fault = "motion timed out";
      return false;
    }
    sleepMs(1.0);  // on the cell clock: in lockstep this is what lets time pass
  }
}

bool CellController::moveTool(const std::vector<Pose>& tool_targets) {
  std::vector<Pose> flange;
  flange.reserve(tool_targets.size());
  for (const auto& t : tool_targets) flange.push_back(t * T_T_E_);
  return move(flange);
}

bool CellController::waitVacuum(bool expect, int ms) {
  const int64_t until = dev_.clock->nowNs() + static_cast<int64_t>(ms) * 1'000'000;
  const auto real_limit = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms + 2000);
  while (dev_.clock->nowNs() < until && std::chrono::steady_clock::now() < real_limit) {
    if (dev_.robot->state().vacuum_sensor == expect) return true;
    sleepMs(2);
  }
  return dev_.robot->state().vacuum_sensor == expect;
}

bool CellController::grabView(Image& out) {
  if (!move({viewPose()})) return false;
  for (int attempt = 0; attempt < 2; ++attempt) {
    const DriverStatus st = dev_.camera->grab(out, cfg_.camera.timeout_ms);
    if (st == DriverStatus::Ok) return true;
    spdlog::warn("cell: camera grab failed: {}", toString(st));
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
  const auto t0 = std::chrono::steady_clock::now();
  while (msSince(t0) < cfg_.controller.robot_timeout_ms) {
    const auto s = dev_.robot->state();
    if (s.link_up && s.have_start) {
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
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  stats_.fault = "no robot: no RSI packet within controller.robot_timeout_ms";
  return State::Fault;
}

State CellController::doScan() {
  ++stats_.scans;
  const ScanSweep sweep = planSweep(cfg_.bin, cfg_.scan, complementary_);
  last_sweep_complementary_ = complementary_;
  if (complementary_) ++stats_.complementary_scans;
  {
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
        if (!move({viewPose()})) return State::Fault;
        r = via;
      }
    }
    if (!r.ok) {
      stats_.fault = std::string("the ") + (complementary_ ? "complementary " : "") + "scan sweep is out of the arm's reach: " +
                     r.reason() + " (check scan.flange_height_m, scan.abc_deg and rsi.kinematics)";
      return State::Fault;
    }
  }
  if (!move({sweep.start})) return State::Fault;
  scan_geo_.T_B_E_start = sweep.start;
  scan_geo_.direction = (sweep.end.translation() - sweep.start.translation()).normalized();
  scan_geo_.T_E_L = cfg_.frames.T_E_L.pose();
  have_scan_geo_ = true;
  // Drain stale pose samples, then record the sweep.
  rsi::PoseSample ps;
  while (dev_.robot->popPose(ps)) {
  }
  poses_.clear();
  const std::size_t expected = static_cast<std::size_t>(sweep.duration_s * 2.0 * cfg_.scanner.rate_hz) + 64;
  if (profiles_.size() < expected) profiles_.resize(expected);
  if (dev_.scanner->start() != DriverStatus::Ok) {
    ++stats_.scan_failures;
    stats_.fault = "the scanner does not start";
    return stats_.scan_failures > 3 ? State::Fault : State::Scan;
  }
  const ScannerCounters c0 = dev_.scanner->counters();
  // The quintic's peak speed is 1.875x its mean: cap it so that the mean is the scan speed.
  const uint64_t id = dev_.robot->sendTrajectory(&sweep.end, 1, 1.875 * cfg_.scan.speed_mps);
  const int64_t sweep_start_ns = dev_.clock->nowNs();
  if (id == 0) {
    stats_.fault = "the robot refused the sweep: " + dev_.robot->lastRefusal();
    return State::Fault;
  }
  std::size_t n = 0;
  int failures = 0;
  bool lost_link = false;
  const auto t0 = std::chrono::steady_clock::now();
  int64_t sweep_end_ns = -1;
  const uint64_t session = dev_.robot->state().session;
  while (true) {
    const auto s = dev_.robot->state();
    if (!s.link_up || s.session != session) {
      lost_link = true;
      break;
    }
    if (stop_ && stop_->load()) {  // SIGTERM or cellctl stop during the sweep: end it now
      dev_.scanner->stop();
      haltMotion();
      stats_.fault = "stopped during the scan";
      return State::Fault;
    }
    if (s.trajectory_id == id && s.trajectory_failed) {
      dev_.scanner->stop();
      stats_.fault = std::string("the scan sweep failed: ") + rsi::describe(s.failure);
      return State::Fault;
    }
    // Done when the sweep has ended and the scanner has delivered every profile up to then.
    if (s.trajectory_id == id && s.trajectory_done && sweep_end_ns < 0) sweep_end_ns = dev_.clock->nowNs();
    if (sweep_end_ns >= 0 && (n == 0 || profiles_[n - 1].stamp_ns >= sweep_end_ns)) break;
    if (msSince(t0) > cfg_.controller.motion_timeout_s * 1000.0) break;
    beat();
    if (n >= profiles_.size()) profiles_.resize(profiles_.size() * 2);
    const DriverStatus st = dev_.scanner->grab(profiles_[n], cfg_.scanner.timeout_ms);
    if (st == DriverStatus::Ok) ++n;
    else if (st == DriverStatus::Timeout && sweep_end_ns >= 0) break;
    else if (st != DriverStatus::Timeout) {
      // A scanner fault ends the sweep at once (no spinning on a driver that fails at once):
      // the arm decelerates, and the scan is judged (and re-done) below.
      ++failures;
      spdlog::warn("cell: the scanner failed during the sweep ({}): {}", toString(st), dev_.scanner->lastError());
      break;
    }
    while (dev_.robot->popPose(ps)) poses_.push_back({ps.stamp_ns, poseFromKuka({ps.xyzabc[0], ps.xyzabc[1], ps.xyzabc[2], ps.xyzabc[3], ps.xyzabc[4], ps.xyzabc[5]})});
  }
  dev_.scanner->stop();
  if (!lost_link && sweep_end_ns < 0) haltMotion();  // the sweep ended early: the arm comes to rest first
  while (dev_.robot->popPose(ps)) poses_.push_back({ps.stamp_ns, poseFromKuka({ps.xyzabc[0], ps.xyzabc[1], ps.xyzabc[2], ps.xyzabc[3], ps.xyzabc[4], ps.xyzabc[5]})});
  if (lost_link) {
    stats_.fault = "robot link lost during the scan";
    return State::Fault;
  }
  const ScannerCounters c1 = dev_.scanner->counters();
  const uint64_t lost = c1.lost - c0.lost;
  const double expected_profiles =
      static_cast<double>(std::max<int64_t>(0, sweep_end_ns - sweep_start_ns)) * 1e-9 * cfg_.scanner.rate_hz;
  // A scan with gaps is not trusted: profile loss, disconnects or corrupt frames -> re-scan.
  if (static_cast<double>(lost) > 0.02 * expected_profiles || failures > 0 || static_cast<double>(n) < 0.9 * expected_profiles) {
    ++stats_.scan_failures;
    spdlog::warn("cell: scan rejected ({} profiles, {} lost, {} failures); re-scanning", n, lost, failures);
    if (stats_.scan_failures > 5) {
      stats_.fault = "the scanner keeps losing profiles";
      return State::Fault;
    }
    ++stats_.rescans;
    return State::Scan;
  }
  std::vector<perception::ProfileView> views;
  views.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Profile& p = profiles_[i];
    views.push_back({p.stamp_ns, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
  }
  perception::ScanAssembler(cfg_.frames.T_E_L.pose()).assemble(views, poses_, cloud_);
  have_view_ = grabView(view_image_);
  if (!have_view_) spdlog::warn("cell: no view image; top faces fall back to the laser patch");
  else if (obs_.on_view) obs_.on_view(view_image_, viewPose() * cfg_.frames.T_E_C.pose());
  return State::Segment;
}

State CellController::doSegment() {
  const auto t0 = std::chrono::steady_clock::now();
  perception::PerceptionInput in;
  in.cloud = &cloud_;
  in.bin = &cfg_.bin;
  in.viewpoint = (cfg_.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
  if (have_view_) {
    in.image = {view_image_.width, view_image_.height, view_image_.data.data()};
    in.camera = &camera_model_;
    in.T_B_C = viewPose() * cfg_.frames.T_E_C.pose();
  }
  if (have_scan_geo_) in.scan = &scan_geo_;
  perception_ = perception::perceive(in, cfg_.perception);
  perception_ms_since_pick_ += msSince(t0);
  if (obs_.on_perception) obs_.on_perception(perception_);
  point_alive_.assign(perception_.cloud.size(), 1);
  candidates_.clear();
  for (const auto& d : perception_.detections) candidates_.push_back({d, Candidate::Pending});
  // Top first: the highest objects are the least occluded and block the others.
  std::stable_sort(candidates_.begin(), candidates_.end(),
                   [](const Candidate& a, const Candidate& b) { return a.det.centroid.z() > b.det.centroid.z(); });
  picked_since_scan_ = false;
  if (perception_.patches.empty()) {
    // Empty from this side: confirm from the other side before stopping (wall blind zones).
    if (!complementary_) {
      complementary_ = true;
      ++stats_.rescans;
      return State::Scan;
    }
    complementary_ = false;
    stats_.bin_empty_seen = true;
    return State::Done;
  }
  complementary_ = false;
  return State::Fit;
}

std::vector<Eigen::Vector3f> CellController::livePoints() const {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(perception_.cloud.size());
  for (std::size_t i = 0; i < perception_.cloud.size(); ++i)
    if (point_alive_[i]) pts.push_back(perception_.cloud.xyz[i]);
  return pts;
}

State CellController::doCheck() {
  const std::vector<Eigen::Vector3f> pts = livePoints();
  for (std::size_t i = 0; i < candidates_.size(); ++i) {
    Candidate& c = candidates_[i];
    if (c.status != Candidate::Pending) continue;
    if (!c.det.graspable) {
      c.status = Candidate::Skipped;
      spdlog::debug("cell: candidate {} ({}) not graspable: extent {:.1f} x {:.1f} mm", i, c.det.kind,
                    c.det.extent_along_m * 1e3, c.det.extent_across_m * 1e3);
      continue;
    }
    RodHit why = RodHit::None;
    std::string reach_why;
    const auto a = findApproach(c.det, cfg_.bin, cfg_.gripper, cfg_.controller, pts, &why,
                                [&](const Pose& T) { return pickReachable(T, 0, reach_why); });
    if (!a && why == RodHit::Unreachable) {
      c.status = Candidate::Skipped;
      ++stats_.skipped_kinematics;
      spdlog::info("cell: candidate {} ({}, at {:.3f} {:.3f} {:.3f}) out of the arm's reach at every tilt: {}", i, c.det.kind,
                   c.det.centroid.x(), c.det.centroid.y(), c.det.centroid.z(), reach_why);
      continue;
    }
    if (!a) {
      c.status = Candidate::Skipped;
      ++stats_.skipped_unreachable;
      spdlog::debug("cell: candidate {} ({}, r {:.1f} mm, at {:.3f} {:.3f} {:.3f}, normal z {:.2f}) not approachable ({})", i,
                    c.det.kind, c.det.radius_m * 1e3, c.det.centroid.x(), c.det.centroid.y(), c.det.centroid.z(),
                    c.det.approach_normal.z(), why == RodHit::Wall ? "wall" : "object");
      continue;
    }
    current_ = static_cast<int>(i);
    approach_ = *a;
    return State::Pick;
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
  ++stats_.rescans;
  return State::Scan;
}

std::array<Pose, 3> CellController::pickPoses(const Pose& contact, int attempt) const {
  const Eigen::Vector3d z = contact.linear().col(2);  // into the surface
  Pose target = contact;
  if (attempt > 0) target.translation() += retryOffset(contact, attempt);
  Pose press = target;
  press.translation() += cfg_.controller.press_depth_m * z;
  Pose above = target;
  above.translation() -= cfg_.controller.approach_distance_m * z;
  Pose safe = above;
  safe.translation().z() =
      std::max(above.translation().z(), cfg_.bin.T_B_bin.pose().translation().z() + cfg_.controller.safe_height_m - 0.25);
  return {safe, above, press};
}

Eigen::Vector3d CellController::retryOffset(const Pose& contact, int attempt) const {
  if (cfg_.controller.retry_mode == "grid" && !retry_grid_.empty())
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
  const auto s = dev_.robot->state();
  const auto& c = s.commanded;
  flange = poseFromKuka({c[0], c[1], c[2], c[3], c[4], c[5]});
  if (s.axis_mode && s.have_start) return s.joints_commanded;
  const rsi::Kinematics& k = dev_.robot->kinematics();
  rsi::Joints q = k.config().reference_deg;
  rsi::Joints out{};
  if (k.inverse(flange, q, out) == rsi::IkStatus::Ok) q = out;
  return q;
}

bool CellController::pickReachable(const Pose& contact, int attempt, std::string& why) const {
  const auto [safe, above, press] = pickPoses(contact, attempt);
  const std::vector<Pose> path = {safe * T_T_E_, above * T_T_E_, press * T_T_E_, above * T_T_E_, safe * T_T_E_,
                                  cfg_.controller.place_pose.pose()};
  Pose from;
  const rsi::Joints q = currentJoints(from);
  const ReachCheck r = checkReach(dev_.robot->kinematics(), from, q, path);
  static const char* kNames[] = {"safe", "approach", "press", "lift", "retreat", "place"};
  if (!r.ok) why = r.reason() + " (" + kNames[std::clamp(r.waypoint, 0, 5)] + ")";
  return r.ok;
}

State CellController::doPick() {
  Candidate& c = candidates_[static_cast<std::size_t>(current_)];
  pick_started_ns_ = dev_.clock->nowNs();
  const Pose contact = approach_.T_B_T;
  retry_grid_.clear();
  if (c.det.has_uncertainty) {
    const auto& uc = cfg_.perception.uncertainty;
    const auto ell = perception::confidenceEllipsoid(contact.translation(), c.det.centroid_cov, uc.level);
    retry_grid_ = perception::correctionGrid(ell, c.det.centroid_cov, uc.grid_step_m, uc.grid_max_points);
  }
  spdlog::debug("cell: picking candidate {} ({}, r {:.1f} mm, length {:.0f} mm, centroid {:.4f} {:.4f} {:.4f}, axis {:.3f} "
                "{:.3f} {:.3f}, contact {:.4f} {:.4f} {:.4f}, {} inliers)",
                current_, c.det.kind, c.det.radius_m * 1e3, c.det.length_m * 1e3, c.det.centroid.x(), c.det.centroid.y(),
                c.det.centroid.z(), c.det.axis.x(), c.det.axis.y(), c.det.axis.z(), contact.translation().x(),
                contact.translation().y(), contact.translation().z(), c.det.inliers);
  bool held = false;
  int attempt = 0;
  for (; attempt <= cfg_.controller.max_retries && !held; ++attempt) {
    std::string why_not;
    if (attempt > 0 && !pickReachable(contact, attempt, why_not)) {
      spdlog::info("cell: retry {} of candidate {} skipped, out of reach: {}", attempt, current_, why_not);
      continue;
    }
    const auto [safe, above, press] = pickPoses(contact, attempt);
    ++stats_.pick_attempts;
    if (!moveTool({safe, above, press})) return State::Fault;
    dev_.robot->setVacuum(true);
    held = waitVacuum(true, cfg_.gripper.vacuum_confirm_ms);
    if (!held) dev_.robot->setVacuum(false);
    if (!moveTool({above, safe})) return State::Fault;
    if (!held) {
      ++stats_.failed_picks;
      spdlog::info("cell: pick attempt {} of candidate {} failed (no vacuum)", attempt + 1, current_);
    }
  }
  if (!held) {
    c.status = Candidate::Failed;
    nlohmann::json j = {{"success", false},
                        {"kind", c.det.kind},
                        {"centroid_m", vec3(c.det.centroid)},
                        {"approach_normal", vec3(c.det.approach_normal)},
                        {"radius_m", c.det.radius_m},
                        {"attempts", attempt},
                        {"tilt_deg", approach_.tilt_deg},
                        {"uncertainty", uncertaintyJson(c.det, cfg_.perception.uncertainty.level)},
                        {"t_ns", dev_.clock->nowNs()}};
    journal_.append(j.dump(), false);
    if (obs_.on_pick) obs_.on_pick(j.dump(), false);
    return State::Check;
  }
  held_offset_ = attempt > 1 ? retryOffset(contact, attempt - 1) : Eigen::Vector3d::Zero();
  if (attempt == 1) ++stats_.first_attempt_success;
  else ++stats_.picks_with_retry;
  c.status = Candidate::Picked;
  c.det.inliers = attempt;  // attempts used, for the journal
  return State::Place;
}

State CellController::doPlace() {
  const Candidate& c = candidates_[static_cast<std::size_t>(current_)];
  if (!move({cfg_.controller.place_pose.pose()})) return State::Fault;
  dev_.robot->setVacuum(false);
  waitVacuum(false, cfg_.gripper.vacuum_confirm_ms);
  ++stats_.picked;
  picked_since_scan_ = true;
  stats_.perception_ms_between_picks.push_back(perception_ms_since_pick_);
  perception_ms_since_pick_ = 0;
  const KukaPose k = kukaFromPose(approach_.T_B_T);
  nlohmann::json j = {{"success", true},
                      {"pick", journal_.counters().picks + 1},
                      {"kind", c.det.kind},
                      {"centroid_m", vec3(c.det.centroid)},
                      {"axis", vec3(c.det.axis)},
                      {"approach_normal", vec3(c.det.approach_normal)},
                      {"radius_m", c.det.radius_m},
                      {"length_m", c.det.length_m},
                      {"pick_pose_kuka", {k.x_mm, k.y_mm, k.z_mm, k.a_deg, k.b_deg, k.c_deg}},
                      {"tilt_deg", approach_.tilt_deg},
                      {"attempts", c.det.inliers},
                      {"pick_s", static_cast<double>(dev_.clock->nowNs() - pick_started_ns_) * 1e-9},
                      {"uncertainty", uncertaintyJson(c.det, cfg_.perception.uncertainty.level)},
                      {"success_offset_m", vec3(held_offset_)},
                      {"patch_size_m", c.det.patch_size_m},
                      {"radius_from_image", c.det.radius_from_image},
                      {"t_ns", dev_.clock->nowNs()}};
  // The journal line is on disk before the next pick starts.
  journal_.append(j.dump(), true);
  if (obs_.on_pick) obs_.on_pick(j.dump(), true);
  return State::DisturbanceCheck;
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
  const Pose T_B_C = viewPose() * cfg_.frames.T_E_C.pose();
  // The picked object's own area is masked too, so occluded remnants below it are skipped.
  const Candidate& picked = candidates_[static_cast<std::size_t>(current_)];
  perception::markDisc(mask, camera_model_, T_B_C, picked.det.centroid,
                       std::max(picked.det.radius_m, 0.5 * picked.det.length_m) + 0.005);
  const auto r = perception::applyDisturbance(perception_.cloud, perception_.patches, mask, camera_model_, T_B_C,
                                              cfg_.perception.disturbance);
  for (int i : r.removed_points) point_alive_[static_cast<std::size_t>(i)] = 0;
  int touched = 0;
  for (auto& c : candidates_) {
    if (c.status != Candidate::Pending) continue;
    if (std::find(r.touched_patches.begin(), r.touched_patches.end(), c.det.patch) != r.touched_patches.end()) {
      c.status = Candidate::Touched;
      ++touched;
    }
  }
  // Touched by something other than the pick itself: a disturbance.
  if (touched > 0) stats_.disturbances_detected += static_cast<uint64_t>(touched);
  view_image_ = std::move(now);
  perception_ms_since_pick_ += msSince(t0);
  if (obs_.on_view) obs_.on_view(view_image_, viewPose() * cfg_.frames.T_E_C.pose());
  return State::Check;
}

}  // namespace cell
