#include "fake_robot.h"

#include <algorithm>
#include <cmath>

namespace cell::test {
namespace {
constexpr double kSpeedMps = 0.5;       // the path speed when the motion sets none
constexpr double kTurnRadPerS = 1.5;    // the rotation speed
constexpr std::size_t kQueue = 100000;  // pose samples kept for popPose

Pose lerp(const Pose& a, const Pose& b, double f) {
  Pose p = Pose::Identity();
  p.translation() = a.translation() + f * (b.translation() - a.translation());
  const Eigen::Quaterniond qa(a.linear()), qb(b.linear());
  p.linear() = qa.slerp(f, qb).toRotationMatrix();
  return p;
}
}  // namespace

FakeRobot::FakeRobot(const RsiConfig& rsi, const std::array<double, 6>& home)
    : rsi_(rsi), kin_(rsi.kinematics), period_ns_(static_cast<int64_t>(rsi.cycle_ms * 1e6)) {
  state_.link_up = true;
  state_.session = 1;
  state_.ready = true;
  state_.actual = state_.commanded = poseFromKuka({home[0], home[1], home[2], home[3], home[4], home[5]});
  history_.push_back({now_ns_, state_.actual});
}

void FakeRobot::sleepUntilNs(int64_t t_ns) const {
  // The clock is the robot's: sleeping is what runs its cycles (a test drives one thread).
  auto* self = const_cast<FakeRobot*>(this);
  while (now_ns_ < t_ns) self->cycle();
}

void FakeRobot::cycle() {
  if (on_cycle_) on_cycle_(*this);
  now_ns_ += period_ns_;
  ++n_.cycles;
  if (!state_.link_up) return;
  if (stop_cycles_ >= 0 && stop_cycles_-- == 0) {
    state_.link_up = false;  // the robot has stopped RSI
    return;
  }
  if (ramp_cycles_ > 0 && --ramp_cycles_ == 0) state_.ramping = false;
  if (moving_ && !frozen_) {
    motion_t_s_ += static_cast<double>(period_ns_) * 1e-9;
    double t = motion_t_s_;
    std::size_t i = 0;
    while (i < seg_s_.size() && t > seg_s_[i]) t -= seg_s_[i++];
    if (i >= seg_s_.size()) {
      state_.commanded = path_.back();
      state_.motion = MotionStatus::Done;
      moving_ = false;
    } else {
      state_.commanded = lerp(path_[i], path_[i + 1], seg_s_[i] > 0 ? t / seg_s_[i] : 1.0);
    }
  }
  if (!frozen_) state_.actual = state_.commanded;
  const StampedPose sp{now_ns_, state_.actual};
  history_.push_back(sp);
  queue_.push_back(sp);
  if (queue_.size() > kQueue) queue_.pop_front();
}

uint64_t FakeRobot::sendMotion(const std::vector<Pose>& targets, double max_speed_mps,
                              const std::vector<rsi::SegmentOptions>& options) {
  options_log_.push_back(options);
  refusal_.clear();
  if (!state_.link_up || !state_.ready) refusal_ = "no RSI session";
  else if (state_.ramping || stop_cycles_ >= 0) refusal_ = "the arm is still decelerating";
  else if (targets.empty()) refusal_ = "no target";
  else if (!refuse_with_.empty()) refusal_ = refuse_with_;
  for (std::size_t k = 0; k < targets.size() && refusal_.empty(); ++k) {
    const Eigen::Vector3d p = targets[k].translation();
    for (int a = 0; a < 3; ++a)
      if (!(p[a] >= rsi_.workspace_min_m[static_cast<std::size_t>(a)] && p[a] <= rsi_.workspace_max_m[static_cast<std::size_t>(a)]))
        refusal_ = "target " + std::to_string(k) + " is outside the workspace box";
  }
  if (!refusal_.empty()) {
    ++n_.refused;
    return 0;
  }
  const double v = max_speed_mps > 0 ? std::min(max_speed_mps, kSpeedMps) : kSpeedMps;
  path_.assign(1, state_.commanded);
  path_.insert(path_.end(), targets.begin(), targets.end());
  seg_s_.clear();
  for (std::size_t i = 0; i + 1 < path_.size(); ++i) {
    const double d = (path_[i + 1].translation() - path_[i].translation()).norm();
    const double ang = Eigen::AngleAxisd(path_[i].linear().transpose() * path_[i + 1].linear()).angle();
    seg_s_.push_back(std::max(d / v, ang / kTurnRadPerS));
  }
  motion_t_s_ = 0;
  moving_ = true;
  state_.motion_id = next_id_++;
  state_.motion = MotionStatus::Moving;
  state_.failure.clear();
  motions_log_.push_back(targets);
  starts_log_.push_back(state_.commanded);
  legs_log_.push_back(options);
  speed_caps_.push_back(max_speed_mps);
  ++n_.motions;
  return state_.motion_id;
}

void FakeRobot::hold() {
  ++n_.holds;
  if (moving_) {
    moving_ = false;
    state_.motion = MotionStatus::Failed;
    state_.failure = "held on request";
  }
  state_.ramping = true;
  ramp_cycles_ = 25;  // 0.1 s at 4 ms
}

void FakeRobot::requestStop() {
  ++n_.stops;
  hold();
  if (stop_cycles_ < 0) stop_cycles_ = 30;
}

void FakeRobot::setVacuum(bool on) {
  if (on == vacuum_out_) return;
  vacuum_out_ = on;
  if (on) ++n_.vacuum_on;
  state_.vacuum_sensor = vacuum_fn_ ? vacuum_fn_(on, state_.actual) : on;
}

bool FakeRobot::popPose(StampedPose& out) {
  if (queue_.empty()) return false;
  out = queue_.front();
  queue_.pop_front();
  return true;
}

Pose FakeRobot::flangeAt(int64_t t_ns) const {
  const auto p = poseAt(history_, t_ns, std::numeric_limits<int64_t>::max() / 4);
  return p ? *p : history_.back().T_B_E;
}

void FakeRobot::dropLink() {
  state_.link_up = false;
  moving_ = false;
}

}  // namespace cell::test
