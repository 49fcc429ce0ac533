#pragma once
// The way between the bin and the place: the rod, and the part the cup holds, against the bin's
// walls (slabs of their thickness up to the rim, seen from both sides). The held part is a
// capsule in the tool frame, from the detection that was picked: a lying cylinder along its
// axis, a standing object's top face down to the bin floor (its length below is not seen).
#include <string>
#include <vector>

#include "common/config_types.h"
#include "common/geometry.h"
#include "controller/controller_config.h"
#include "perception/pipeline.h"

namespace cell {

/// A capsule in the tool frame T (cup at the origin, z into the part).
struct HeldPart {
  Eigen::Vector3d a_T{0, 0, 0}, b_T{0, 0, 0};
  double radius = 0;
};

/// The part `d` picked with the cup at `T_B_T` (frame B), grown by `margin_m`; a cylinder's
/// length is taken 20 % longer than measured (its ends may be hidden); a standing object is at
/// least `standing_radius_m` wide below its top (a bottle under its cap).
HeldPart heldPart(const perception::Detection& d, const Pose& T_B_T, const BinGeometry& bin, double margin_m,
                  double standing_radius_m = 0);

/// A lying cylinder `d` as long as the scan allows (points in frame B), as heldPart is to take
/// it: its seen length is d.length_m about the axis point under the centroid. Beyond each end,
/// along the axis, it may go on wherever the points over its line are higher than its top would
/// be (something lies on it) or there are none (hidden, or taken away with a part picked since);
/// it ends in the first 5 mm along which most points are lower than its top (the surface drops
/// away there), or where it would come closer than its radius and 5 mm to a wall's inner face;
/// up to `max_extra_m`. The detection returned gives heldPart's capsule those ends (a seen end
/// keeps heldPart's margin). A top face, one with nothing hidden, and one that is not a number,
/// come back unchanged.
perception::Detection withHiddenEnds(const perception::Detection& d, const std::vector<Eigen::Vector3f>& points,
                                     const BinGeometry& bin, double max_extra_m);

/// `held` (a lying body as withHiddenEnds gives it) with its neck: when `neck` is a thinner
/// cylinder (under `neck_ratio` of its radius) on the same axis (within 10 deg and half the
/// body's radius), no farther than a diameter beyond one of its ends (a bottle's shoulder), the
/// detection returned gives heldPart's capsule (the body's radius) a length over the neck too:
/// the neck comes out of the bin with the body. Otherwise `held` unchanged.
perception::Detection withNeck(const perception::Detection& held, const perception::Detection& neck, double neck_ratio);

/// Distance from the rod (and the held part, may be null) to the nearest wall, negative inside
/// one; the rod's radius and the gripper clearance are taken off.
double wallClearance(const Pose& T_B_T, const BinGeometry& bin, const GripperConfig& g, const HeldPart* held);

/// The lowest point (B z) of the held part with the cup at T_B_T.
double lowestPoint(const Pose& T_B_T, const HeldPart& held);

/// The smallest wallClearance along the tool path from `from` through `to` (sampled as in
/// firstWallHit).
double minWallClearance(const Pose& from, const std::vector<Pose>& to, const BinGeometry& bin, const GripperConfig& g,
                        const HeldPart* held, double step_m);

/// Where the straight way from a to b (B) crosses the middle of a bin wall, seen from above
/// (its height on the way there); false when both ends are on the same side of the walls.
bool wallCrossing(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const BinGeometry& bin, Eigen::Vector3d& at);

/// The shortest distance between the segments a0..a1 and b0..b1.
double segmentDistance(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& b0, const Eigen::Vector3d& b1);

/// The tool path from `from` through `to` (straight lines, orientation slerped), sampled every
/// `step_m` (and at least every 2 deg of turn): the first sample that comes closer to a wall
/// than 0, or -1 when all are clear. `why` names where.
int firstWallHit(const Pose& from, const std::vector<Pose>& to, const BinGeometry& bin, const GripperConfig& g,
                 const HeldPart* held, double step_m, std::string* why = nullptr);

/// The safe pose over the approach pose `above` (the cup at it, its z into the part): the cup
/// at height `safe_z` (B), reached from above without a corner where it can be. Up the cup's
/// own axis when that takes at most `max_along_m` (the cup's way down it then stays inside the
/// rod's place at the contact, which the approach check found clear) and keeps the rod clear
/// of the walls on the way to `above`; else straight above `above`. `above` itself when
/// `safe_z` is less than `min_rise_m` above it (a segment of a few millimetres would only hold
/// up the corners beside it), or when the way cannot be judged (a pose or height that is not a
/// number).
Pose safePoseOver(const Pose& above, double safe_z, double min_rise_m, double max_along_m, const BinGeometry& bin,
                  const GripperConfig& g);

}  // namespace cell
