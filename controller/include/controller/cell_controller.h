#pragma once
// The cell's state machine. One thread (the controller thread) calls step() until Done or
// Fault; perception runs here. Every transition is checked against the table, logged and
// counted; exceptions are caught at this boundary and become Fault (hold, then clean stop).
#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <limits>
#include <optional>
#include <vector>

#include "common/camera_model.h"
#include "controller/approachability.h"
#include "controller/cell_config.h"
#include "controller/cell_wait.h"
#include "controller/devices.h"
#include "controller/journal.h"
#include "controller/scan_plan.h"
#include "drivers/types.h"
#include "perception/image.h"
#include "perception/pipeline.h"

namespace cell {

struct HeldPart;

enum class State { Init, WaitRobot, Scan, Segment, Fit, Check, Pick, Place, DisturbanceCheck, Done, Paused, Fault };
const char* toString(State s);
/// The transition table: is `from -> to` allowed?
bool transitionAllowed(State from, State to);

/// Where the cell's time went, on the cell clock [s]: by state (scans, perception, planning,
/// camera for the disturbance check, pick and place), and within pick and place the arm moving
/// (its command running), settling (command done, arm not yet there), the vacuum and the retries.
/// floor_s: every motion of the run at the fastest the limits allow (rest to rest at each
/// waypoint, the sweeps at scan.speed_mps): cycle efficiency = floor_s / the run's time.
struct TimeBook {
  double scans_s = 0, perception_s = 0, planning_s = 0, camera_s = 0, pick_place_s = 0, other_s = 0;
  double motion_s = 0, settle_s = 0, vacuum_s = 0, retries_s = 0;
  double floor_s = 0;
  TimeBook& operator+=(const TimeBook& o) {
    for (auto [a, b] : {std::pair{&scans_s, o.scans_s}, {&perception_s, o.perception_s}, {&planning_s, o.planning_s},
                        {&camera_s, o.camera_s}, {&pick_place_s, o.pick_place_s}, {&other_s, o.other_s},
                        {&motion_s, o.motion_s}, {&settle_s, o.settle_s}, {&vacuum_s, o.vacuum_s},
                        {&retries_s, o.retries_s}, {&floor_s, o.floor_s}})
      *a += b;
    return *this;
  }
};

struct CellStats {
  /// The cell clock from run()'s start to its end state (Done or Fault); the stop that follows
  /// (the arm ramped to rest, the link left to go quiet) is not in it.
  double run_s = 0;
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
  uint64_t blends_refused = 0;       ///< motions sent stopping at each waypoint because a blend would not clear
  uint64_t blended_motions = 0;      ///< motions sent through via waypoints without stopping
  /// The slowest motion against its floor (its time over the floor's), of those with a floor of
  /// 0.3 s or more that ran without a pause: 1 is the arm at the limits all along.
  double worst_motion_vs_floor = 0;
  uint64_t isolated_picks = 0;       ///< picks made without a new image: nothing picked since was near them
  uint64_t planned_during_place = 0; ///< picks (or looks, scans) chosen while the arm placed the last part
  uint64_t partial_scans = 0;        ///< re-scans of only the part of the bin that changed (in scans, not in rescans)
  uint64_t transitions = 0;
  uint64_t journal_write_errors = 0;  ///< journal writes that failed (the robot held until written)
  bool bin_empty_seen = false;     ///< a fresh scan found no region
  double bin_moved_m = -1;         ///< the last fresh scan's bin check: how far the bin is from bin.T_B_bin (-1: not located)
  double bin_moved_deg = -1;
  bool part_on_gripper = false;    ///< the run ended with the vacuum on (journaled: the next start waits for an ack)
  std::string fault;               ///< why the cell went to Fault
  std::vector<double> perception_ms_between_picks;
  TimeBook time;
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
  State run(const std::atomic<bool>& stop, std::atomic<bool>* pause = nullptr);
  /// The operator's requests (each may be null), read on the controller thread.
  struct Controls {
    /// Pause: a motion on its way is held where it is (decelerating within the limits), else
    /// the cell stops between steps; resume goes on from there. The cell sets it itself to
    /// hold for the operator (a bin that has moved beyond controller.bin_check's limits).
    std::atomic<bool>* pause = nullptr;
    /// Set by `cellctl ack-gripper`: the part the journal says may be on the gripper is gone.
    /// Until then a start waits (Paused, with the reason) before any motion.
    std::atomic<bool>* ack_gripper = nullptr;
    /// Set by `cellctl new-bin` while paused: a new journal segment, `new_bin_id`, and a fresh
    /// scan on resume. Cleared when done.
    std::atomic<bool>* new_bin = nullptr;
    std::function<std::string()> new_bin_id;
  };
  State run(const std::atomic<bool>& stop, const Controls& controls);
  /// The current state (any thread).
  State state() const { return state_.load(std::memory_order_acquire); }
  /// Steady-clock time of the last sign of life of the state machine (each step and each
  /// wait): the systemd watchdog is fed only while this is recent (any thread).
  int64_t heartbeatNs() const { return wait_.heartbeatNs(); }
  const CellStats& stats() const { return stats_; }
  /// Bring the robot to hold and send the clean stop; keep the link answered until the robot
  /// stops or `timeout_ms` passes on the cell clock.
  void holdAndStop(int timeout_ms);

 private:
  struct Candidate {
    perception::Detection det;
    enum Status { Pending, Picked, Skipped, Touched, Failed } status = Pending;
    int attempts = 0;  ///< pick attempts made on it
    /// The part as the way out of the bin takes it: `det` with the ends the scan did not see
    /// (withHiddenEnds).
    perception::Detection held;
  };

  void transition(State to, const std::string& why);
  State act(State s);
  State doInit();
  State doWaitRobot();
  State doScan();
  State doSegment();
  State doFit();
  State doCheck();
  State doPick();
  State doPlace();
  State doDisturbance();
  /// Check the reach of the sweep from the current pose (through the view pose if needed)
  /// and move to its start. False with stats_.fault set when it cannot.
  bool goToSweepStart(const ScanSweep& sweep);
  /// Record the planned sweep, judge it and assemble the cloud: the next state.
  State acquireScan(const ScanSweep& sweep);
  /// Send a motion through flange targets and wait until the arm has followed it. False with
  /// stats_.fault set when refused, failed, stopped, lost, stalled or timed out.
  /// `legs[i].via`: pass through target i without stopping, where the blended path keeps the
  /// rod (and `held`, the part on the cup) as clear of the walls as the straight one and stays
  /// in reach (else it stops at each); `legs[i].straight_head_m / straight_tail_m`: the parts
  /// of the way to target i that stay straight (the press, the lift). Speed caps are set here.
  bool move(const std::vector<Pose>& flange_targets, const std::vector<rsi::SegmentOptions>& legs = {},
            const HeldPart* held = nullptr);
  bool moveTool(const std::vector<Pose>& tool_targets, const std::vector<rsi::SegmentOptions>& legs = {});
  /// Clears the vias in `opts` whose corner would not keep clear of the walls; false when none
  /// is left or the blended path leaves the arm's reach.
  bool blendClear(const Pose& start, const std::vector<Pose>& targets, std::vector<rsi::SegmentOptions>& opts,
                  const HeldPart* held) const;
  /// Send and wait. A pause asked for on the way holds the arm where it is (Paused); on resume
  /// the motion goes on from there along its path, or, when a new bin was said meanwhile and
  /// the cup holds nothing, goes back the way it came to where it began and the step is left
  /// (left_for_new_bin_): nothing planned on the old bin is done in the new one.
  bool sendAndWait(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& opts,
                   const HeldPart* held);
  enum class MotionEnd { Reached, Failed, Paused };
  /// Wait for motion `id`: reached (the arm has followed), failed (stats_.fault says why), or
  /// a pause was asked for (nothing done yet: the caller holds).
  MotionEnd waitMotion(uint64_t id);
  /// The arm held for a pause: brought to rest, Paused until resumed (a new bin said meanwhile
  /// is journaled) or stopped. Resumed: back in the state it was held in.
  enum class HoldEnd { Resumed, ResumedNewBin, Stopped };
  HoldEnd holdForPause();
  /// A new bin said under a paused cell (controls_.new_bin, or one noticed before): journaled,
  /// new_bin_pending_. False while its header cannot be written (the cell stays paused).
  bool takeNewBin();
  /// Take the request from controls_.new_bin without journaling it yet (new_bin_deferred_):
  /// is there one?
  bool noticeNewBin();
  /// Everything known of the bin that was there: the next scan is a full one of the new bin.
  void forgetBin();
  bool pauseRequested() const { return controls_.pause && controls_.pause->load(); }
  /// Tool poses of one pick attempt at `contact`: safe, above, press.
  std::array<Pose, 3> pickPoses(const Pose& contact, int attempt) const;
  /// Offset of the contact point for retry `attempt` (>= 1) of the current candidate.
  Eigen::Vector3d retryOffset(const Pose& contact, int attempt) const;
  /// Can the arm go from where it is through a pick of `det` at `contact` (attempt
  /// `attempt`), lift and place, the part clear of the walls on the way? The reason when not.
  bool pickReachable(const perception::Detection& det, const Pose& contact, int attempt, std::string& why) const;
  /// Flange targets from the retreat above a pick at `contact` to the place: up until the held
  /// part clears the rim, over the place if the place is lower, the place. Empty (the reason
  /// in `why`) when no height up to the workspace's top clears the walls.
  std::vector<Pose> placePath(const perception::Detection& det, const Pose& contact, int attempt, std::string& why) const;
  /// One pick attempt: approach, press, vacuum, lift. Held? False in `ok` on a failed motion.
  bool pickAttempt(const Pose& contact, int attempt, bool& ok);
  rsi::Joints currentJoints(Pose& flange) const;
  /// b lies on the straight line a -> c (within a degree) with no turn: a via there is no corner.
  static bool inLine(const Pose& a, const Pose& b, const Pose& c);
  bool grabView(Image& out);
  bool waitVacuum(bool expect, int ms);
  void setVacuum(bool on);
  State dispatch(State s);
  /// Write a journal line; on a write error hold the robot and retry until it is written or
  /// a stop is requested (the record stays in memory meanwhile).
  void journalPick(const std::string& line, bool success);
  bool stopRequested() const { return stop_ && stop_->load(); }
  std::vector<Eigen::Vector3f> livePoints() const;
  /// What perception gets: the assembled cloud, the bin, the view image when there is one.
  perception::PerceptionInput perceptionInput() const;
  Pose viewPose() const { return cfg_.camera.view_pose.pose(); }
  Pose cameraPose() const { return viewPose() * cfg_.frames.T_E_C.pose(); }

  CellConfig cfg_;
  CellDevices dev_;
  Journal& journal_;
  CellObserver obs_;
  CellWait wait_;
  CameraModel camera_model_;
  Pose T_E_T_, T_T_E_;
  MotionLimits traj_limits_;  ///< what the endpoint builds trajectories with
  std::atomic<State> state_{State::Init};
  State paused_from_ = State::Init;
  std::string hold_reason_;  ///< why the cell holds itself (Paused), for the transition
  bool vacuum_on_ = false;  ///< the valve as last commanded
  bool new_bin_pending_ = false;
  bool new_bin_deferred_ = false;  ///< a new bin said, its journal segment not yet begun
  std::string deferred_bin_id_;
  std::string new_bin_error_;  ///< the last failure to journal a new bin (logged once)
  bool in_pick_place_ = false;  ///< the time book: motion, settle and vacuum are booked in Pick and Place
  bool in_retry_ = false;       ///< ... and a retry's under retries
  CellStats stats_;
  // Scan and perception state.
  std::vector<Profile> profiles_;
  perception::OrganizedCloud cloud_;
  Image view_image_;
  bool have_view_ = false;
  perception::PerceptionOutput perception_;
  std::vector<uint8_t> point_alive_;
  /// The undersides of lying parts picked since the scan, as the disturbance check left them:
  /// what lay under them is unseen (solid for the rod, with the live points).
  std::vector<Eigen::Vector3f> under_picked_;
  static constexpr double kWithPartM = 0.004;  ///< a point this close to a picked part's solid went with it
  static constexpr double kPickedMarginM = 0.005;  ///< the image changed this far around a picked part's solid
  static constexpr double kRestGapM = 0.01;  ///< a higher part this close to a picked one may have lain on it
  std::vector<Candidate> candidates_;
  int current_ = -1;
  std::vector<Eigen::Vector3d> retry_grid_;  ///< correction grid of the current candidate
  Eigen::Vector3d held_offset_ = Eigen::Vector3d::Zero();  ///< the correction the pick held with
  int held_attempt_ = 0;  ///< the attempt (0 first) that held
  perception::ScanGeometry scan_geo_;
  bool have_scan_geo_ = false;
  Approach approach_;
  /// What Check decides on: the candidate to pick (with its approach), else the first that
  /// waits for a look, else neither (-1).
  struct Choice {
    int pick = -1;
    Approach approach;
    int look = -1;
  };
  Choice choose();
  /// Choose the next pick for the arm at `place_flange`, while it moves there.
  void planAhead(const Pose& place_flange);
  struct Planned {
    bool valid = false;
    Choice choice;
    Pose from = Pose::Identity();
  } planned_;
  std::optional<Pose> plan_from_;     ///< while planning ahead: the pose the arm will be at
  /// Cartesian mode reports no joints: those the arm has at the end of the last motion sent,
  /// followed along its path from the joints it began with (the wrist keeps the turn it took
  /// on the way; solved afresh from the reference, a pose may come out on the other branch).
  struct KnownJoints {
    bool valid = false;
    Pose flange = Pose::Identity();
    rsi::Joints q{};
  } known_joints_;
  bool plan_during_motion_ = false;   ///< waitMotion plans ahead once the motion runs
  /// Pixels of the last image that changed where nothing was picked (empty after a scan), and
  /// the camera pose of that image.
  perception::Mask moved_px_;
  Pose moved_T_B_C_ = Pose::Identity();
  /// Would the rod at T_B_T pass over what the last image saw move?
  bool rodOverMoved(const Pose& T_B_T) const;
  double scan_way_s_ = 0;             ///< the last scan's way to its sweep's start (for the debug log)
  bool view_pending_ = false;         ///< the last scan's view is still to be taken (when it holds something)
  double view_s_ = 0;                 ///< the time book: the scan's view taken in this state
  /// The camera's view of the scan just made (to the view pose, the image).
  void takeScanView();
  /// The bin located in the fresh full scan (controller.bin_check): false (with the fault) when
  /// it has moved beyond the hold limits.
  bool checkBin();
  Pose plan_target_ = Pose::Identity();
  /// An interval of bin y (empty when y0 > y1).
  struct Span {
    double y0 = 1e9, y1 = -1e9;
    bool valid() const { return y0 <= y1; }
    void add(double a, double b) { y0 = std::min(y0, a), y1 = std::max(y1, b); }
  };
  Span changed_;  ///< what changed since the last scan (picked, pressed on, seen to move)
  Span partial_;  ///< the scan in progress covers only this (valid), merged into cloud_ (from the same side)
  Span unseen_;   ///< what the last (empty) sweep did not see: the confirmation from the other side covers it
  /// The approach pose lies this much further out than controller.approach_distance_m: room
  /// for the corner into the straight descent (and out of the straight lift) to round.
  static constexpr double kBlendLeadM = 0.04;
  /// The highest point of what is left in the bin (B z; -inf before a scan): a way over the
  /// wall goes straight once the part is above it.
  double pile_top_z_ = -std::numeric_limits<double>::infinity();
  /// The straight part of the descent onto a part and of the lift off it (the press included).
  double straightPart() const { return cfg_.controller.approach_distance_m + cfg_.controller.press_depth_m; }
  static constexpr double kChangeMarginM = 0.05;  ///< beyond a change: shadows, neighbours that settle
  static constexpr double kPartialMaxShare = 0.7;  ///< a larger change is scanned whole
  void markChanged(const perception::Detection& d);
  /// Is `d`, or the rod on its way to `T_B_T` (may be null: the object alone), within
  /// controller.disturbance_gap_m of one of `changed` (picked or pressed on since the camera
  /// last looked, or beside such)?
  bool nearChange(const perception::Detection& d, const Pose* T_B_T, const std::vector<perception::Detection>& changed) const;
  /// Tool waypoints to put between `from` and `to` (tool poses) so that the rod and the held
  /// part (may be null) stay clear of the walls: none when the straight way is clear, else up
  /// until over the rim, across, down. False when no height below the workspace's top clears.
  bool overTheWall(const Pose& from, const Pose& to, const HeldPart* held, std::vector<Pose>& way) const;
  /// The lowest point on the way with the cup at T_B_T: the held part's, else the rod's at the cup.
  double lowestOnWay(const Pose& T_B_T, const HeldPart* held) const;
  /// overTheWall's short way (up over the pile, straight over the wall where the line
  /// crosses it, down): false when there is none below the workspace's top.
  bool tentWay(const Pose& from, const Pose& to, const HeldPart* held, double rim, std::vector<Pose>& way) const;
  std::vector<perception::Detection> unimaged_;         ///< picked or pressed on since the last image
  std::vector<perception::Detection> unimaged_picked_;  ///< ... of them, picked (masked in the diff)
  int scans_without_pick_ = 0;
  bool complementary_ = false;  ///< the next sweep is the complementary one
  bool last_sweep_complementary_ = false;
  bool picked_since_scan_ = false;
  double perception_ms_since_pick_ = 0;
  int64_t pick_started_ns_ = 0;
  const std::atomic<bool>* stop_ = nullptr;
  Controls controls_;
  bool left_for_new_bin_ = false;  ///< the step's motion went back out for a new bin: Scan next
};

}  // namespace cell
