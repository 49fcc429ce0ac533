#pragma once
// The cell's state machine. One thread (the controller thread) calls step() until Done or
// Fault; perception runs here. Every transition is checked against the table, logged and
// counted; exceptions are caught at this boundary and become Fault (hold, then clean stop).
#include <atomic>

#include "common/clock.h"
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/camera_model.h"
#include "controller/approachability.h"
#include "controller/cell_config.h"
#include "controller/devices.h"
#include "controller/journal.h"
#include "drivers/types.h"
#include "perception/pipeline.h"

namespace cell {

enum class State { Init, WaitRobot, Scan, Segment, Fit, Check, Pick, Place, DisturbanceCheck, Done, Paused, Fault };
const char* toString(State s);
/// The transition table: is `from -> to` allowed?
bool transitionAllowed(State from, State to);

struct CellStats {
  uint64_t picked = 0;
  uint64_t pick_attempts = 0;
  uint64_t failed_picks = 0;
  uint64_t first_attempt_success = 0;
  uint64_t picks_with_retry = 0;
  uint64_t scans = 0;
  uint64_t rescans = 0;
  uint64_t complementary_scans = 0;  ///< sweeps from the other side (empty-bin confirmation, nothing pickable)
  uint64_t scan_failures = 0;
  uint64_t camera_failures = 0;
  uint64_t disturbances_detected = 0;
  uint64_t skipped_unreachable = 0;  ///< no collision-free approach
  uint64_t skipped_kinematics = 0;   ///< approach, pick, lift or place out of the arm's reach
  uint64_t transitions = 0;
  bool bin_empty_seen = false;     ///< a fresh scan found no region
  std::string fault;               ///< why the cell went to Fault
  std::vector<double> perception_ms_between_picks;
};

/// Observers of the state machine (telemetry, progress display); called on the controller thread.
struct CellObserver {
  std::function<void(State from, State to, const std::string& why)> on_transition;
  std::function<void(const std::string& journal_line, bool success)> on_pick;
  std::function<void(const perception::PerceptionOutput&)> on_perception;
  /// A new camera view was taken (for the scan or the disturbance check), camera pose in B.
  std::function<void(const Image& view, const Pose& T_B_C)> on_view;
};

class CellController {
 public:
  CellController(const CellConfig& cfg, CellDevices dev, Journal& journal, CellObserver obs = {});
  /// Run one state's action; returns the new state.
  State step();
  /// Step until Done or Fault, or until `stop` turns true (then hold and clean stop).
  State run(const std::atomic<bool>& stop, const std::atomic<bool>* pause = nullptr);
  State state() const { return state_; }
  /// Steady-clock time of the last sign of life of the state-machine loop (each step and each
  /// wait iteration): the systemd watchdog is fed only while this is recent.
  int64_t heartbeatNs() const { return heartbeat_ns_.load(std::memory_order_acquire); }
  const CellStats& stats() const { return stats_; }
  /// Bring the robot to hold and send the clean stop; keep the link answered until the robot
  /// stops or `timeout_ms` passes.
  void holdAndStop(int timeout_ms);
  /// Hold the robot and wait (on the cell clock, bounded) until the arm is at rest: the motion
  /// in progress decelerates within its limits; the next one can start from where it stopped.
  void haltMotion();

 private:
  struct Candidate {
    perception::Detection det;
    enum Status { Pending, Picked, Skipped, Touched, Failed } status = Pending;
  };

  void transition(State to, const std::string& why);
  State doInit();
  State doWaitRobot();
  State doScan();
  State doSegment();
  State doCheck();
  State doPick();
  State doPlace();
  State doDisturbance();
  bool move(const std::vector<Pose>& flange_targets);
  bool moveTool(const std::vector<Pose>& tool_targets);
  /// Tool poses of one pick attempt at `contact`: safe, above, press.
  std::array<Pose, 3> pickPoses(const Pose& contact, int attempt) const;
  /// Offset of the contact point for retry `attempt` (>= 1) of the current candidate.
  Eigen::Vector3d retryOffset(const Pose& contact, int attempt) const;
  /// Can the arm go from where it is through a pick at `contact` (attempt `attempt`), lift
  /// and place? The reason when not.
  bool pickReachable(const Pose& contact, int attempt, std::string& why) const;
  rsi::Joints currentJoints(Pose& flange) const;
  bool grabView(Image& out);
  bool waitVacuum(bool expect, int ms);
  void sleepMs(double ms) const;
  std::vector<Eigen::Vector3f> livePoints() const;
  Pose viewPose() const { return cfg_.camera.view_pose.pose(); }

  CellConfig cfg_;
  CellDevices dev_;
  Journal& journal_;
  CellObserver obs_;
  CameraModel camera_model_;
  Pose T_E_T_, T_T_E_;
  State state_ = State::Init;
  State paused_from_ = State::Init;
  CellStats stats_;
  // Scan and perception state.
  std::vector<Profile> profiles_;
  std::vector<StampedPose> poses_;
  perception::OrganizedCloud cloud_;
  Image view_image_;
  bool have_view_ = false;
  perception::PerceptionOutput perception_;
  std::vector<uint8_t> point_alive_;
  std::vector<Candidate> candidates_;
  int current_ = -1;
  std::vector<Eigen::Vector3d> retry_grid_;
  Eigen::Vector3d held_offset_ = Eigen::Vector3d::Zero();  ///< the correction the pick held with  ///< correction grid of the current candidate
  perception::ScanGeometry scan_geo_;
  bool have_scan_geo_ = false;
  Approach approach_;
  int scans_without_pick_ = 0;
  bool complementary_ = false;  ///< the next sweep is the complementary one
  bool last_sweep_complementary_ = false;
  bool picked_since_scan_ = false;
  double perception_ms_since_pick_ = 0;
  int64_t pick_started_ns_ = 0;
  const std::atomic<bool>* stop_ = nullptr;
  std::atomic<int64_t> heartbeat_ns_{0};
  void beat() { heartbeat_ns_.store(steadyClock().nowNs(), std::memory_order_release); }
};

}  // namespace cell
