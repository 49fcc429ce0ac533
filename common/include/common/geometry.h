#pragma once
// One pose type for the whole cell: Eigen::Isometry3d, SI units (metres, radians).
// Naming: T_A_B maps points expressed in frame B into frame A (p_A = T_A_B * p_B).
// Frames: B robot base/world, E end effector (flange), L laser, C camera, T tool.
// KUKA millimetres and degrees exist only in KukaPose and at the RSI boundary.
#include <Eigen/Geometry>

namespace cell {

using Pose = Eigen::Isometry3d;

/// KUKA frame X, Y, Z [mm] and A, B, C [deg] with R = Rz(A) * Ry(B) * Rx(C).
struct KukaPose {
  double x_mm = 0, y_mm = 0, z_mm = 0;
  double a_deg = 0, b_deg = 0, c_deg = 0;
};

/// Rotation R = Rz(a) * Ry(b) * Rx(c), angles in radians.
Eigen::Matrix3d rotationFromAbc(double a_rad, double b_rad, double c_rad);

/// Inverse of rotationFromAbc. Returns a in (-pi, pi], b in [-pi/2, pi/2], c in (-pi, pi].
/// At gimbal lock (|b| = pi/2, where only a - c or a + c is defined) c is set to 0.
Eigen::Vector3d abcFromRotation(const Eigen::Matrix3d& r);

Pose poseFromKuka(const KukaPose& k);
KukaPose kukaFromPose(const Pose& pose);

/// Pose from a translation [m] and KUKA angles [deg] (the config form of a transform).
Pose poseFromXyzAbc(const Eigen::Vector3d& xyz_m, const Eigen::Vector3d& abc_deg);

/// Rotation that maps +z onto `direction` (unit), with the least rotation.
Eigen::Matrix3d rotationZTo(const Eigen::Vector3d& direction);

/// Interpolate between two poses: linear in position, slerp in orientation; s in [0, 1].
Pose interpolate(const Pose& a, const Pose& b, double s);

constexpr double kPi = 3.14159265358979323846;
constexpr double deg2rad(double d) { return d * kPi / 180.0; }
constexpr double rad2deg(double r) { return r * 180.0 / kPi; }

}  // namespace cell

#include <cstdint>
#include <optional>
#include <vector>

namespace cell {

/// A flange pose sample T_B_E on the monotonic clock.
struct StampedPose {
  int64_t stamp_ns = 0;
  Pose T_B_E = Pose::Identity();
};

/// Pose at time t from samples sorted by stamp: interpolated between the neighbours,
/// empty when t lies outside [first, last] by more than `max_extrapolation_ns`
/// (then the nearest end sample is used within that margin).
std::optional<Pose> poseAt(const std::vector<StampedPose>& samples, int64_t t_ns,
                           int64_t max_extrapolation_ns = 0);

}  // namespace cell
