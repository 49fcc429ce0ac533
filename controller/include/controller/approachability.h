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

struct Approach {
  Pose T_B_T;          ///< tool pose at contact
  double tilt_deg = 0; ///< from the estimated approach normal
};

/// The smallest-tilt free approach of a detection, or empty (the reason in `why`). With
/// `reachable`, a collision-free approach must also pass it (the arm's reach, limits and
/// wrist singularity); `why` is Unreachable when only that failed.
std::optional<Approach> findApproach(const perception::Detection& d, const BinGeometry& bin, const GripperConfig& g,
                                     const ControllerConfig& c, const std::vector<Eigen::Vector3f>& points, RodHit* why,
                                     const std::function<bool(const Pose&)>& reachable = {});

}  // namespace cell
