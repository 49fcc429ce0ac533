#pragma once
// A motion held on its way (a pause): where on its path the arm stopped, and the two ways on
// from there, both along the path it was planned on: forward through the rest of its
// waypoints, or back through the ones it passed to where it began.
#include <vector>

#include "common/geometry.h"
#include "kuka_rsi/trajectory.h"

namespace cell {

/// The index of the target the arm at `at` was heading to on the path start -> targets[0] ->
/// ... (straight between waypoints; a blended corner lies near both of its segments): the
/// segment nearest to `at`, position and turn (a radian counted as `m_per_rad` metres). An
/// empty path gives 0.
int heldSegment(const Pose& start, const std::vector<Pose>& targets, const Pose& at, double m_per_rad = 0.1);

struct HeldWay {
  std::vector<Pose> targets;
  std::vector<rsi::SegmentOptions> options;  ///< one per target
};

/// On from segment `k` (heldSegment): the targets not yet reached, with their options.
HeldWay wayForward(const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options, int k);

/// Back from segment `k` to `start` through the targets passed, in reverse, stopping at each
/// (no blend: the straight lines the arm came along); each leg keeps the speed cap of the
/// segment it runs along.
HeldWay wayBack(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options, int k);

}  // namespace cell
