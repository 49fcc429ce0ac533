#pragma once
// The robot as the controller sees it: poses in metres and radians (T_B_E, the flange in the
// robot base), joints as the kinematic model's rsi::Joints, motions that are taken or refused
// with a reason, hold, stop and the gripper's IO. The RSI endpoint is adapted to it in one
// place (RsiRobot, where mm/deg are converted); tests use an in-process fake.
#include <cstdint>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "kuka_rsi/kinematics.h"
#include "kuka_rsi/trajectory.h"

namespace cell {

namespace rsi {
class RsiEndpoint;
}

/// What became of the motion the state names (RobotState::motion_id).
enum class MotionStatus {
  None,    ///< no motion sent in this session
  Moving,  ///< in progress
  Done,    ///< the command has reached the last target (the arm may still lag: followed())
  Failed,  ///< refused at take time or ended short of its target: RobotState::failure says why
};
const char* toString(MotionStatus s);

struct RobotState {
  bool link_up = false;
  uint64_t session = 0;     ///< counts link-ups: a change means the robot went silent in between
  bool ready = false;       ///< the session's start pose is known: motions can be sent
  uint64_t motion_id = 0;   ///< the active (or last finished) motion
  MotionStatus motion = MotionStatus::None;
  std::string failure;      ///< why the motion failed, one sentence (MotionStatus::Failed)
  bool ramping = false;     ///< decelerating to rest (hold, stop, a refused motion)
  bool vacuum_sensor = false;
  Pose actual = Pose::Identity();     ///< where the arm is (the robot's own measurement)
  Pose commanded = Pose::Identity();  ///< where it is told to be
  bool axis_mode = false;
  rsi::Joints joints_commanded{};     ///< axis mode: the commanded joints

  /// The arm has caught up with the command (its own speed limit may lag it): the position
  /// differs by less than kFollowedM.
  bool followed() const { return (actual.translation() - commanded.translation()).norm() < kFollowedM; }
  static constexpr double kFollowedM = 50e-6;
};

class Robot {
 public:
  virtual ~Robot() = default;
  virtual RobotState state() const = 0;
  /// A motion from the commanded pose through the flange targets (T_B_E). Its id, or 0 when
  /// refused: lastRefusal() says why. `max_speed_mps` > 0 caps the peak speed; `options`
  /// (empty, or one per target) caps single segments and marks targets passed through.
  virtual uint64_t sendMotion(const std::vector<Pose>& targets, double max_speed_mps = 0,
                              const std::vector<rsi::SegmentOptions>& options = {}) = 0;
  virtual std::string lastRefusal() const = 0;
  /// Decelerate to rest within the limits; the motion in progress ends as failed.
  virtual void hold() = 0;
  /// Hold, then end the session cleanly (the robot's own stop).
  virtual void requestStop() = 0;
  virtual void setVacuum(bool on) = 0;
  /// The next measured flange pose with its stamp on the cell clock (for scans); false when
  /// none is queued.
  virtual bool popPose(StampedPose& out) = 0;
  virtual const rsi::Kinematics& kinematics() const = 0;
};

/// The RSI endpoint behind the Robot interface.
class RsiRobot final : public Robot {
 public:
  explicit RsiRobot(rsi::RsiEndpoint& ep) : ep_(ep) {}
  RobotState state() const override;
  uint64_t sendMotion(const std::vector<Pose>& targets, double max_speed_mps = 0,
                      const std::vector<rsi::SegmentOptions>& options = {}) override;
  std::string lastRefusal() const override;
  void hold() override;
  void requestStop() override;
  void setVacuum(bool on) override;
  bool popPose(StampedPose& out) override;
  const rsi::Kinematics& kinematics() const override;

 private:
  rsi::RsiEndpoint& ep_;
};

}  // namespace cell
