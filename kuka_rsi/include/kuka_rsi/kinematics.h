#pragma once
// Forward and inverse kinematics of a 6-axis KUKA arm with an ortho-parallel base and a
// spherical wrist (KR 5 arc, KR 6, KR 16, KR 30 ... families), in KUKA's own joint
// conventions: A1..A6 in degrees, A1 positive turns the arm clockwise seen from above,
// A2 = -90 and A3 = +90 put the upper arm vertical and the forearm horizontal, the flange z
// axis points out of the flange. Geometry from KUKA-style link lengths (metres):
//
//   A2 sits shoulder_offset forward of A1 and shoulder_height above the base; the upper arm
//   is upper_arm long; the wrist centre lies forearm along the forearm and elbow_offset above
//   it (the "A3 offset"); the flange is flange_length beyond the wrist centre.
//
// The pose is the flange in the RSI base frame B; `base_in_root` places B in the robot's root
// frame (identity when the RSI corrections are in the robot base). Every call is real-time
// safe: fixed-size Eigen only, no allocation, no exceptions.
#include <array>
#include <cstdint>
#include <string>

#include "common/config_types.h"
#include "common/geometry.h"

namespace cell::rsi {

using Joints = std::array<double, 6>;  ///< A1..A6 [deg]

struct KinematicsConfig {
  std::string model = "KR 5 arc";     ///< informative
  double shoulder_offset_m = 0.180;   ///< A1 axis to A2 axis, horizontal
  double shoulder_height_m = 0.400;   ///< base plane to A2 axis
  double upper_arm_m = 0.600;         ///< A2 to A3
  double forearm_m = 0.620;           ///< A3 to the wrist centre, along the forearm
  double elbow_offset_m = 0.120;      ///< A3 to the forearm axis, perpendicular
  double flange_m = 0.115;            ///< wrist centre to the flange face
  Joints min_deg{-155, -180, -15, -350, -130, -350};
  Joints max_deg{155, 65, 158, 350, 130, 350};
  /// Axis speed limits A1..A6 [deg/s] (KR 5 arc data sheet): the planner slows a motion so that
  /// no axis exceeds its own; the simulated robot in axis mode follows at most this fast.
  Joints max_speed_dps{154, 154, 228, 343, 384, 721};
  double wrist_singularity_margin_deg = 5.0;  ///< |A5| below this counts as singular
  double reach_margin_m = 0.005;      ///< stay this far inside the stretched arm
  /// Joint configuration that selects the IK branch when there is no current one (the
  /// simulated robot's home, the first pose of a plan).
  Joints reference_deg{0, -90, 90, 0, 90, 0};
  PoseConfig base_in_root{};

  template <class V>
  void visit(V& v) {
    v("model", model);
    v("shoulder_offset_m", shoulder_offset_m, -2.0, 2.0);
    v("shoulder_height_m", shoulder_height_m, -2.0, 3.0);
    v("upper_arm_m", upper_arm_m, 0.05, 3.0);
    v("forearm_m", forearm_m, 0.05, 3.0);
    v("elbow_offset_m", elbow_offset_m, -1.0, 1.0);
    v("flange_m", flange_m, 0.0, 1.0);
    v("min_deg", min_deg, -720.0, 720.0);
    v("max_deg", max_deg, -720.0, 720.0);
    v("max_speed_dps", max_speed_dps, 1.0, 5000.0);
    v("wrist_singularity_margin_deg", wrist_singularity_margin_deg, 0.0, 45.0);
    v("reach_margin_m", reach_margin_m, 0.0, 0.5);
    v("reference_deg", reference_deg, -720.0, 720.0);
    v("base_in_root", base_in_root);
  }
};

enum class IkStatus : uint8_t {
  Ok,
  OutOfReach,     ///< the wrist centre is beyond the stretched (or folded) arm
  JointLimit,     ///< every geometric solution violates a joint limit
  WristSingular,  ///< the only solutions within limits have |A5| inside the margin
  NotFinite,      ///< the pose contains NaN or infinity
};
const char* toString(IkStatus s);

/// One inverse-kinematics branch: shoulder front/back, elbow up/down, wrist flip.
struct IkBranch {
  Joints q{};
  IkStatus status = IkStatus::OutOfReach;
};

class Kinematics {
 public:
  static constexpr int kBranches = 8;

  explicit Kinematics(const KinematicsConfig& cfg = {});

  /// Flange pose T_B_E of joint values.
  Pose forward(const Joints& q) const noexcept;
  /// Wrist centre in B of joint values (diagnostics, tests).
  Eigen::Vector3d wristCentre(const Joints& q) const noexcept;

  /// All eight branches for a flange pose. A4 and A6 are brought within 180 deg of `ref`
  /// where the limits allow (they turn through more than one revolution). At the wrist
  /// singularity A4 keeps its `ref` value and A6 takes the rest of the wrist rotation.
  void inverseAll(const Pose& T_B_E, const Joints& ref, std::array<IkBranch, kBranches>& out) const noexcept;
  /// The valid branch nearest `ref` (largest joint change weighted towards the main axes);
  /// the status says why none is valid.
  IkStatus inverse(const Pose& T_B_E, const Joints& ref, Joints& out) const noexcept;

  /// Limits and wrist singularity of a joint vector.
  IkStatus check(const Joints& q) const noexcept;
  /// Distance used to pick the nearest branch.
  static double jointDistance(const Joints& a, const Joints& b) noexcept;

  const KinematicsConfig& config() const { return cfg_; }

 private:
  KinematicsConfig cfg_;
  Pose T_root_B_, T_B_root_;
};

}  // namespace cell::rsi
