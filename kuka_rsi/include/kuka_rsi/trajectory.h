#pragma once
// Time-parameterised Cartesian trajectories of the flange (frame B, SI units): straight lines
// in position with slerp in orientation, through up to kMaxSegments waypoints.
//
// Each segment follows the time-optimal jerk-limited rest-to-rest profile (seven phases:
// jerk, constant acceleration, jerk, cruise, and the mirror image) of its path parameter
// s in [0, 1], under the tighter of the translation and the rotation limits (and the segment's
// speed cap). A waypoint marked `via` is passed through, not stopped at: the next segment
// starts while this one decelerates (the two displacements add), so the corner is rounded
// and the arm does not stop. A segment's straight head or tail (SegmentOptions) limits the
// overlaps at its ends to what keeps that part on its line. The overlap is at most half of either segment, so the path stays
// in the triangle of the corner's three waypoints (a convex workspace box that holds the
// waypoints holds the path); the acceleration and jerk of both segments of a corner are
// lowered by its angle so that their sum stays within the limits, and the built trajectory is
// sampled every millisecond and its overlaps shortened until the velocity, acceleration and
// jerk of the sum are within the limits everywhere.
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

/// The normalised rest-to-rest profile s(t) of one segment, 0 -> 1.
struct Profile {
  double u = 0;   ///< peak speed
  double ap = 0;  ///< peak acceleration
  double j = 0;   ///< jerk
  double tj = 0;  ///< one jerk phase
  double ta = 0;  ///< the whole ramp up (and down)
  double tc = 0;  ///< cruise
  double duration() const { return 2 * ta + tc; }
  double pos(double t) const;
  /// The time-optimal profile of distance 1 under speed v, acceleration a and jerk j.
  static Profile make(double v, double a, double j);

 private:
  double rampPos(double t) const;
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
  /// Profiles, overlaps and their check for the segments already set (vias only with use_via).
  void plan(const MotionLimits& limits, const SegmentOptions* options, bool use_via);
  void place(const double* overlap);
  /// The initial overlap at corner i cut to what keeps the straight heads and tails straight.
  double straightOverlap(int i, double overlap, const SegmentOptions* options) const;
  /// The largest excess over the limits of the sampled sum (1 = at the limit), and when.
  double worstExcess(const MotionLimits& limits, double& at_s) const;
  std::array<Segment, kMaxSegments> segs_{};
  int n_ = 0;
  uint64_t id_ = 0;
  double duration_ = 0;
  double blended_s_ = 0;
};

}  // namespace cell::rsi
