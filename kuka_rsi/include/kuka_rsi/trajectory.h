#pragma once
// Time-parameterised Cartesian trajectories of the flange (frame B, SI units): straight lines
// in position with slerp in orientation, through up to kMaxSegments waypoints.
//
// Each segment's path parameter s in [0, 1] ramps up to a cruise rate, cruises and ramps down,
// each ramp the time-optimal jerk-limited one (jerk, constant acceleration, jerk) for the
// change it makes, under the tighter of the translation and the rotation limits (and the
// segment's speed cap). A waypoint marked `via` is passed through, not stopped at: the next
// segment ramps up while this one ramps down, over the same time and with the same shape, so
// the two velocities blend linearly into each other and the corner is one velocity change
// (from this segment's cruise velocity to the next one's) under the limits: the corner is
// rounded, and where both segments have room for their ramps it costs no time of its own.
// The rates are the fastest for which every segment has that room (a short segment between
// corners goes slower). A segment's
// straight head or tail (SegmentOptions) keeps the ramp at that end off that part. Each
// segment's ramps lie within it, so the path stays in the triangle of each corner's three
// waypoints (a convex workspace box that holds the waypoints holds the path). The built
// trajectory is sampled every millisecond; a corner where the sum would exceed a limit (the
// composition of two turns) is made a stop.
//
// sample() is real-time safe: no allocation, no locks, no exceptions.
#include <array>
#include <cstdint>

#include "common/geometry.h"
#include "kuka_rsi/config.h"

namespace cell::rsi {

/// Per-target options of a trajectory.
struct SegmentOptions {
  double cap_mps = 0;  ///< this segment's peak speed at most this (0: the limits')
  bool via = false;    ///< pass through this target without stopping (not for the last)
  /// This segment's first (head) and last (tail) metres stay on its straight line: a rounded
  /// corner at either end takes only what lies beyond them (none: the corner is not rounded).
  /// The press and the lift of a pick are straight; the corners around them may still round.
  double straight_head_m = 0;
  double straight_tail_m = 0;
};

/// A jerk-limited ramp of a velocity fraction g from 0 to 1 (or, read backwards, 1 to 0):
/// |g'| <= ap, |g''| <= j, over ta; its integral over the ramp is ta / 2.
struct SpeedRamp {
  double ap = 0;  ///< peak rate of change of g
  double j = 0;   ///< rate of change of g'
  double tj = 0;  ///< one jerk phase
  double ta = 0;  ///< the whole ramp
  /// The shortest ramp under g' <= a, g'' <= j.
  static SpeedRamp make(double a, double j);
  double pos(double t) const;  ///< integral of g from 0 to t (t in [0, ta])
};

/// One segment's path parameter s(t), 0 -> 1: up to the rate u over `up`, cruise for tc, and
/// down over `down`.
struct Profile {
  double u = 0;  ///< cruise rate (1/s)
  SpeedRamp up, down;
  double tc = 0;  ///< cruise
  double duration() const { return up.ta + tc + down.ta; }
  double pos(double t) const;
};

class Trajectory {
 public:
  static constexpr int kMaxSegments = 16;

  /// Build from `start` through `targets` (n <= kMaxSegments), with per-target options (may
  /// be null: stop at each, the limits' speed). False if n is out of range or a pose is not
  /// finite.
  bool build(const Pose& start, const Pose* targets, int n, const MotionLimits& limits, uint64_t id,
             const SegmentOptions* options = nullptr);
  /// Flange pose t seconds after the trajectory started (clamped to [0, duration]).
  Pose sample(double t_s) const;
  double duration() const { return duration_; }
  Pose endPose() const;
  /// The i-th target (0 <= i < segments()).
  Pose waypoint(int i) const;
  Pose startPose() const;
  uint64_t id() const { return id_; }
  int segments() const { return n_; }
  /// When segment i (0 <= i < segments()) starts and ends on the trajectory's clock (a
  /// corner's blend runs from the next segment's start to this one's end).
  double segmentStart(int i) const { return segs_[static_cast<std::size_t>(i)].t0; }
  double segmentEnd(int i) const { return segs_[static_cast<std::size_t>(i)].t0 + segs_[static_cast<std::size_t>(i)].prof.duration(); }
  /// Seconds the overlaps at via waypoints take off the segments' own durations (0 when it
  /// stops at each; a trajectory is blended only where that is faster than stopping).
  double blendedSeconds() const { return blended_s_; }

  /// The time-optimal rest-to-rest duration of one segment of length_m and angle_rad under
  /// the limits (translation and rotation each; the longer counts), the speed capped at
  /// `speed_cap_mps` when > 0: the duration of a segment of this trajectory that stops at
  /// both ends, and the motion floor that bench-cell compares with.
  static double fastestDuration(double length_m, double angle_rad, const MotionLimits& limits, double speed_cap_mps = 0);

 private:
  struct Segment {
    Eigen::Vector3d p0, p1;      ///< start and end
    Eigen::Quaterniond q0, q1;   ///< start and end orientation (q1 on q0's side)
    Eigen::Vector3d axis{0, 0, 1};  ///< the turn q0 -> q1 about this axis (q0's frame) ...
    double angle = 0;               ///< ... by this much
    Profile prof;
    double t0 = 0;
  };
  /// Rates, ramps and their check for the segments already set (vias only with use_via).
  void plan(const MotionLimits& limits, const SegmentOptions* options, bool use_via);
  /// The rates and ramps for the corners marked in `blend`; false if the rates did not settle.
  bool solve(const MotionLimits& limits, const SegmentOptions* options, const std::array<bool, kMaxSegments>& blend);
  /// The largest excess over the limits of the sampled sum (1 = at the limit), and when.
  double worstExcess(const MotionLimits& limits, double& at_s) const;
  std::array<Segment, kMaxSegments> segs_{};
  int n_ = 0;
  uint64_t id_ = 0;
  double duration_ = 0;
  double blended_s_ = 0;
};

}  // namespace cell::rsi
