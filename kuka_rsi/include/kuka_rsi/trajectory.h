#pragma once
// Time-parameterised Cartesian trajectories of the flange (frame B, SI units): straight lines
// in position with slerp in orientation, through up to kMaxSegments waypoints, stopping at
// each. Every segment follows the quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, whose peak
// velocity, acceleration and jerk are 1.875 L/T, 5.7735 L/T^2 and 60 L/T^3; T is the
// smallest duration that keeps all three within the configured limits (translation and
// rotation alike). sample() is real-time safe: no allocation, no locks, no exceptions.
#include <array>
#include <cstdint>

#include "common/geometry.h"
#include "kuka_rsi/config.h"

namespace cell::rsi {

class Trajectory {
 public:
  static constexpr int kMaxSegments = 16;

  /// Build from `start` through `targets` (n <= kMaxSegments). False if n is out of range or a
  /// pose is not finite.
  bool build(const Pose& start, const Pose* targets, int n, const MotionLimits& limits, uint64_t id);
  /// Flange pose t seconds after the trajectory started (clamped to [0, duration]).
  Pose sample(double t_s) const;
  double duration() const { return n_ ? segs_[n_ - 1].t0 + segs_[n_ - 1].T : 0.0; }
  Pose endPose() const;
  /// The i-th target (0 <= i < segments()).
  Pose waypoint(int i) const;
  Pose startPose() const;
  uint64_t id() const { return id_; }
  int segments() const { return n_; }

  /// Duration of one segment of length_m and angle_rad under the limits.
  static double segmentDuration(double length_m, double angle_rad, const MotionLimits& limits);
  /// The time-optimal rest-to-rest duration of the same segment under the same limits (a
  /// jerk-limited 7-phase profile, translation and rotation each; the longer counts), the
  /// speed capped at `speed_cap_mps` when > 0: the motion floor that bench-cell compares with.
  static double fastestDuration(double length_m, double angle_rad, const MotionLimits& limits, double speed_cap_mps = 0);

 private:
  struct Segment {
    Eigen::Vector3d p0, p1;
    Eigen::Quaterniond q0, q1;
    double t0 = 0, T = 0;
  };
  std::array<Segment, kMaxSegments> segs_{};
  int n_ = 0;
  uint64_t id_ = 0;
};

}  // namespace cell::rsi
