#pragma once
// Suction-cup grasp physics of the simulated cell.
#include <string>
#include <vector>

#include "common/rng.h"
#include "drivers/config.h"
#include "drivers/sim/world.h"

namespace cell::sim {

/// The gripper: a suction cup at the tip of a rod. Tool frame T: origin at the cup, z along
/// the rod pointing out of the gripper (the approach direction).
struct GripperGeometry {
  double rod_radius_m = 0.012;
  double rod_length_m = 0.25;
};

enum class GraspResult { Ok, NoObject, PositionOff, AngleOff, RodHitsWall, RodHitsObject };
const char* toString(GraspResult r);

struct GraspOutcome {
  GraspResult result = GraspResult::NoObject;
  int object = -1;          ///< index of the object under the cup
  double distance_m = 0;    ///< cup centre to the nearest surface
  double angle_deg = 0;     ///< approach vs surface normal
  int hit_object = -1;      ///< RodHitsObject: the object the rod touches
  double hit_along_m = 0;   ///< RodHitsObject: where, from the cup back along the rod
};

/// Would a vacuum grasp with the cup at T_B_T hold an object? The cup centre must be within
/// the position tolerance of the true surface, the approach within the angle tolerance of the
/// surface normal, and the rod clear of the walls and every other object.
GraspOutcome evaluateGrasp(const World& world, const Pose& T_B_T, const GripperGeometry& g,
                           const SimConfig& cfg);

/// True when the rod of a gripper at T_B_T intersects a bin wall (used by the tests and the
/// collision counters of the simulated cell).
bool rodHitsWall(const World& world, const Pose& T_B_T, const GripperGeometry& g);

/// A part held by the cup: its surface samples in the tool frame T (taken at the grasp).
struct HeldPart {
  int object = -1;
  std::vector<Eigen::Vector3d> samples_T;
  Eigen::Vector3d centre_T{0, 0, 0};  ///< the samples' bounding sphere
  double radius = 0;
};
/// The held part of object `index` grasped with the cup at T_B_T (samples about 8 mm apart).
HeldPart holdPart(const World& world, int index, const Pose& T_B_T);

/// True when, with the cup at T_B_T, the rod or the held part (may be null) is inside a bin
/// wall: the whole path of the arm is checked with it in the simulated cell.
bool transitHitsWall(const World& world, const Pose& T_B_T, const GripperGeometry& g, const HeldPart* held);

/// Lift object `index` out of the world. Objects that touched it settle again, and each is
/// nudged (moved a few millimetres) with cfg.nudge_probability. Returns the indices moved.
std::vector<int> liftObject(World& world, int index, const SimConfig& cfg, Rng& rng);

}  // namespace cell::sim
