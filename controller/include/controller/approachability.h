#pragma once
// Approachability: the gripper rod as a cylinder against the bin walls (finite planes: the
// inner faces up to the rim) and against the scanned points of the other objects. When the
// straight approach collides, the smallest free tilt within the limit is searched; a lying
// cylinder is approached from a direction rotated about its axis (the cup stays on the
// surface normal), a top face by tilting the approach away from the obstacle.
#include <functional>
#include <optional>
#include <vector>

#include "common/config_types.h"
#include "common/geometry.h"
#include "controller/controller_config.h"
#include "perception/pipeline.h"

namespace cell {

enum class RodHit { None, Wall, Object, Unreachable };

/// Does the rod of a tool at T_B_T (cup at the origin, rod along -z) hit a wall or one of the
/// points (frame B)? A point counts when it is inside the rod's cylinder (radius plus
/// clearance) beyond `ignore_below_m` from the cup (closer ones are the target's). With the
/// target given, a point that is not on the target's own surface (within the clearance of its
/// cylinder, or of its top face and its side) also counts when the rod passes under it, within
/// the radius across: the scan sees from above, and under a seen point may be a body it did not
/// see (a standing neighbour's side beside the cup, one that overhangs it).
RodHit rodCollision(const Pose& T_B_T, const BinGeometry& bin, const GripperConfig& g,
                    const std::vector<Eigen::Vector3f>& points, double ignore_below_m = 0.012,
                    const perception::Detection* target = nullptr);

/// A detected object as a solid cylinder (B): a lying cylinder's fit, a standing object's top
/// face down to `floor_z`.
struct Solid {
  Eigen::Vector3d mid = Eigen::Vector3d::Zero(), u = Eigen::Vector3d::UnitZ();  ///< middle, axis
  double half = 0;    ///< half its length
  double radius = 0;
  bool lying = false;
};
Solid solidOf(const perception::Detection& d, double floor_z);
/// Is q within `tol` of the solid (inside, or on its surface)?
bool insideSolid(const Solid& s, const Eigen::Vector3d& q, double tol);
/// Points on a lying solid's underside (the half below its axis), about `step` apart: what lay
/// under it is unseen, and a rod over them counts it as solid. None for a standing one.
std::vector<Eigen::Vector3f> undersidePoints(const Solid& s, double step);

/// Does the rod of a tool at T_B_T (from the cup up its length) come within its radius and the
/// clearance of another detected object's body: a lying cylinder's fitted solid, or a standing
/// object's top face down to `floor_z` (B)? The scan sees a lying cylinder's upper half, its
/// fit gives the rest (the side and underside beside a cup that reaches down past it).
bool rodMeetsBody(const Pose& T_B_T, const GripperConfig& g, const perception::Detection& other, double floor_z);

/// Is `b` a lying cylinder on the axis of the lying cylinder `a`: axes within 10 deg, and b's
/// axis middle within half a's radius of a's axis line (a piece of the same object, or a neck)?
bool coaxialPiece(const perception::Detection& a, const perception::Detection& b);

/// Of `others`, those the rod of a grasp of `target` must keep clear of: fits that passed the
/// quality gate (a poor fit's solid is no body), other than the target and pieces of it
/// (coaxial within the radius, the same radius within a quarter).
std::vector<const perception::Detection*> bodiesBeside(const perception::Detection& target,
                                                       const std::vector<const perception::Detection*>& others);

struct Approach {
  Pose T_B_T;          ///< tool pose at contact
  double tilt_deg = 0; ///< from the estimated approach normal
};

/// The smallest-tilt free approach of a detection, or empty (the reason in `why`). With
/// `reachable`, a collision-free approach must also pass it (the arm's reach, limits and
/// wrist singularity); `why` is Unreachable when only that failed. `bodies` (from
/// bodiesBeside) are other objects' fitted solids the rod must keep clear of as well.
std::optional<Approach> findApproach(const perception::Detection& d, const BinGeometry& bin, const GripperConfig& g,
                                     const ControllerConfig& c, const std::vector<Eigen::Vector3f>& points, RodHit* why,
                                     const std::function<bool(const Pose&)>& reachable = {},
                                     const std::vector<const perception::Detection*>& bodies = {});

}  // namespace cell
