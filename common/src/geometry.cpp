#include "common/geometry.h"

#include <algorithm>
#include <cmath>

namespace cell {

Eigen::Matrix3d rotationFromAbc(double a_rad, double b_rad, double c_rad) {
  return (Eigen::AngleAxisd(a_rad, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(b_rad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(c_rad, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Vector3d abcFromRotation(const Eigen::Matrix3d& r) {
  // R = Rz(A) Ry(B) Rx(C):  r20 = -sin B,  r21 = cos B sin C,  r22 = cos B cos C,
  //                          r00 = cos A cos B,  r10 = sin A cos B.
  const double cos_b = std::hypot(r(0, 0), r(1, 0));
  const double b = std::atan2(-r(2, 0), cos_b);
  double a = 0.0;
  double c = 0.0;
  if (cos_b > 1e-9) {
    a = std::atan2(r(1, 0), r(0, 0));
    c = std::atan2(r(2, 1), r(2, 2));
  } else {
    // Gimbal lock: with C = 0 both B = +90 and B = -90 give r01 = -sin A, r11 = cos A.
    a = std::atan2(-r(0, 1), r(1, 1));
  }
  // atan2 returns [-pi, pi]; fold -pi onto +pi so that the range is (-pi, pi].
  auto fold = [](double v) { return v <= -kPi + 1e-15 ? kPi : std::min(v, kPi); };
  return {fold(a), b, fold(c)};
}

Pose poseFromKuka(const KukaPose& k) {
  Pose p = Pose::Identity();
  p.linear() = rotationFromAbc(deg2rad(k.a_deg), deg2rad(k.b_deg), deg2rad(k.c_deg));
  p.translation() = Eigen::Vector3d(k.x_mm, k.y_mm, k.z_mm) * 1e-3;
  return p;
}

KukaPose kukaFromPose(const Pose& pose) {
  const Eigen::Vector3d abc = abcFromRotation(pose.linear());
  const Eigen::Vector3d t = pose.translation() * 1e3;
  return {t.x(), t.y(), t.z(), rad2deg(abc.x()), rad2deg(abc.y()), rad2deg(abc.z())};
}

Pose poseFromXyzAbc(const Eigen::Vector3d& xyz_m, const Eigen::Vector3d& abc_deg) {
  Pose p = Pose::Identity();
  p.linear() = rotationFromAbc(deg2rad(abc_deg.x()), deg2rad(abc_deg.y()), deg2rad(abc_deg.z()));
  p.translation() = xyz_m;
  return p;
}

Eigen::Matrix3d rotationZTo(const Eigen::Vector3d& direction) {
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), direction.normalized())
      .toRotationMatrix();
}

Pose interpolate(const Pose& a, const Pose& b, double s) {
  const Eigen::Quaterniond qa(a.linear());
  const Eigen::Quaterniond qb(b.linear());
  Pose out = Pose::Identity();
  out.linear() = qa.slerp(s, qb).toRotationMatrix();
  out.translation() = (1.0 - s) * a.translation() + s * b.translation();
  return out;
}

}  // namespace cell

namespace cell {

std::optional<Pose> poseAt(const std::vector<StampedPose>& samples, int64_t t_ns,
                           int64_t max_extrapolation_ns) {
  if (samples.empty()) return std::nullopt;
  if (t_ns <= samples.front().stamp_ns) {
    if (samples.front().stamp_ns - t_ns > max_extrapolation_ns) return std::nullopt;
    return samples.front().T_B_E;
  }
  if (t_ns >= samples.back().stamp_ns) {
    if (t_ns - samples.back().stamp_ns > max_extrapolation_ns) return std::nullopt;
    return samples.back().T_B_E;
  }
  const auto it = std::lower_bound(samples.begin(), samples.end(), t_ns,
                                   [](const StampedPose& s, int64_t t) { return s.stamp_ns < t; });
  const StampedPose& b = *it;
  const StampedPose& a = *(it - 1);
  const double s = static_cast<double>(t_ns - a.stamp_ns) / static_cast<double>(b.stamp_ns - a.stamp_ns);
  return interpolate(a.T_B_E, b.T_B_E, s);
}

}  // namespace cell
