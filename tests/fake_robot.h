#pragma once
// An in-process robot and clock for the controller's state-machine tests. The robot's cycles
// run inside the clock's sleepUntilNs: every wait of the controller (and of the mock sensors)
// moves the arm, so a whole run is one thread, deterministic and fast, with no UDP. Motions
// follow their waypoints at a constant speed; faults are injected by the test.
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "common/clock.h"
#include "controller/robot.h"
#include "kuka_rsi/config.h"
#include "kuka_rsi/kinematics.h"

namespace cell::test {

class FakeRobot final : public Robot, public Clock {
 public:
  FakeRobot(const RsiConfig& rsi, const std::array<double, 6>& home_xyzabc);

  // Clock: virtual time; sleeping runs robot cycles up to the wake time.
  int64_t nowNs() const override { return now_ns_; }
  void sleepUntilNs(int64_t t_ns) const override;

  // Robot
  RobotState state() const override { return state_; }
  uint64_t sendMotion(const std::vector<Pose>& targets, double max_speed_mps = 0,
                      const std::vector<rsi::SegmentOptions>& options = {}) override;
  std::string lastRefusal() const override { return refusal_; }
  void hold() override;
  void requestStop() override;
  void setVacuum(bool on) override;
  bool popPose(StampedPose& out) override;
  const rsi::Kinematics& kinematics() const override { return kin_; }

  // For the mock sensors and the tests.
  Pose flangeAt(int64_t t_ns) const;
  /// What the vacuum sensor reads after the output changed (default: on -> held).
  void setVacuumFn(std::function<bool(bool on, const Pose& T_B_E)> fn) { vacuum_fn_ = std::move(fn); }
  /// Calls fn(robot) at the start of every cycle (fault injection by time or by state).
  void onCycle(std::function<void(FakeRobot&)> fn) { on_cycle_ = std::move(fn); }
  /// The link goes down (the robot is silent) from now on.
  void dropLink();
  /// The arm stops following: the command and the arm stand still, the motion never ends.
  void freeze(bool frozen) { frozen_ = frozen; }
  /// Motions are refused with this reason ("" again accepts).
  void refuseMotions(std::string reason) { refuse_with_ = std::move(reason); }

  struct Counters {
    uint64_t cycles = 0, motions = 0, refused = 0, holds = 0, stops = 0, vacuum_on = 0;
  };
  const Counters& counters() const { return n_; }
  /// Every motion taken: its flange targets.
  const std::vector<std::vector<Pose>>& motions() const { return motions_log_; }
  /// The speed cap each motion was sent with (0: none).
  const std::vector<double>& speedCaps() const { return speed_caps_; }
  /// The options each motion was sent with (empty: none).
  const std::vector<std::vector<rsi::SegmentOptions>>& optionsLog() const { return options_log_; }
  /// Each motion of motions() with where it started (the commanded pose when it was sent)
  /// and its options.
  const std::vector<Pose>& startsLog() const { return starts_log_; }
  const std::vector<std::vector<rsi::SegmentOptions>>& legsLog() const { return legs_log_; }

 private:
  void cycle();
  RsiConfig rsi_;
  rsi::Kinematics kin_;
  mutable int64_t now_ns_ = 1'000'000'000;
  int64_t period_ns_;
  RobotState state_;
  std::string refusal_;
  std::string refuse_with_;
  // The motion in progress: the path from where it started, at constant speed.
  std::vector<Pose> path_;
  std::vector<double> seg_s_;  ///< duration of each segment
  double motion_t_s_ = 0;
  bool moving_ = false;
  int ramp_cycles_ = 0;
  int stop_cycles_ = -1;  ///< >= 0: the session ends after this many cycles
  bool frozen_ = false;
  bool vacuum_out_ = false;
  std::function<bool(bool, const Pose&)> vacuum_fn_;
  std::function<void(FakeRobot&)> on_cycle_;
  std::deque<StampedPose> queue_;
  std::vector<StampedPose> history_;
  std::vector<std::vector<Pose>> motions_log_;
  std::vector<double> speed_caps_;
  std::vector<std::vector<rsi::SegmentOptions>> options_log_;
  std::vector<Pose> starts_log_;
  std::vector<std::vector<rsi::SegmentOptions>> legs_log_;
  Counters n_;
  uint64_t next_id_ = 1;
};

}  // namespace cell::test
