#include "controller/robot.h"

#include "kuka_rsi/rsi_endpoint.h"

namespace cell {

const char* toString(MotionStatus s) {
  switch (s) {
    case MotionStatus::None: return "none";
    case MotionStatus::Moving: return "moving";
    case MotionStatus::Done: return "done";
    case MotionStatus::Failed: return "failed";
  }
  return "?";
}

namespace {
Pose fromKuka(const std::array<double, 6>& v) { return poseFromKuka({v[0], v[1], v[2], v[3], v[4], v[5]}); }
}  // namespace

// The one place where the endpoint's millimetres and degrees become poses.
RobotState RsiRobot::state() const {
  const rsi::EndpointState e = ep_.state();
  RobotState s;
  s.link_up = e.link_up;
  s.session = e.session;
  s.ready = e.have_start;
  s.motion_id = e.trajectory_id;
  if (e.trajectory_id == 0) s.motion = MotionStatus::None;
  else if (e.trajectory_failed) s.motion = MotionStatus::Failed;
  else if (e.trajectory_done) s.motion = MotionStatus::Done;
  else s.motion = MotionStatus::Moving;
  if (e.trajectory_failed) s.failure = rsi::describe(e.failure);
  s.ramping = e.ramping;
  s.vacuum_sensor = e.vacuum_sensor;
  s.actual = fromKuka(e.actual);
  s.commanded = fromKuka(e.commanded);
  s.axis_mode = e.axis_mode;
  s.joints_commanded = e.joints_commanded;
  return s;
}

uint64_t RsiRobot::sendMotion(const std::vector<Pose>& targets, double max_speed_mps,
                              const std::vector<rsi::SegmentOptions>& options) {
  // Options that do not match the targets one to one are a caller's slip: stop at each.
  const bool use = options.size() == targets.size();
  return ep_.sendTrajectory(targets.data(), static_cast<int>(targets.size()), max_speed_mps, use ? options.data() : nullptr);
}

std::string RsiRobot::lastRefusal() const { return ep_.lastRefusal(); }
void RsiRobot::hold() { ep_.hold(); }
void RsiRobot::requestStop() { ep_.requestStop(); }
void RsiRobot::setVacuum(bool on) { ep_.setVacuum(on); }

bool RsiRobot::popPose(StampedPose& out) {
  rsi::PoseSample ps;
  if (!ep_.popPose(ps)) return false;
  out = {ps.stamp_ns, fromKuka(ps.xyzabc)};
  return true;
}

const rsi::Kinematics& RsiRobot::kinematics() const { return ep_.kinematics(); }

}  // namespace cell
