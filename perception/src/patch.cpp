#include "perception/patch.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace cell::perception {

Cloud extractPatch(const Cloud& cloud, const std::vector<int>& indices) {
  Cloud p;
  p.xyz.reserve(indices.size());
  const bool n = cloud.normals.size() == cloud.size();
  const bool c = cloud.curvature.size() == cloud.size();
  for (int i : indices) {
    p.xyz.push_back(cloud.xyz[i]);
    if (n) p.normals.push_back(cloud.normals[i]);
    if (c) p.curvature.push_back(cloud.curvature[i]);
  }
  return p;
}

PatchPca patchPca(const Cloud& patch) {
  PatchPca out;
  if (patch.size() < 3) return out;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : patch.xyz) mean += p.cast<double>();
  mean /= static_cast<double>(patch.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : patch.xyz) {
    const Eigen::Vector3d d = p.cast<double>() - mean;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  out.mean = mean;
  out.normal = es.eigenvectors().col(0);
  out.major = es.eigenvectors().col(2);
  const Eigen::Vector3d mid = es.eigenvectors().col(1);
  // Surface variation with the largest eigenvalue replaced by the middle one: equal to the usual
  // lambda_min / sum for a round patch, but a long, narrow patch (a lying tube seen along its
  // length) is not made to look flat by its length.
  const auto& ev = es.eigenvalues();
  const double tr = 2 * ev(1) + ev(0);
  out.surface_variation = tr > 0 ? ev(0) / tr : 0.0;
  out.plane_rms = std::sqrt(std::max(0.0, ev(0)) / static_cast<double>(patch.size()));
  Eigen::Vector3d nsum = Eigen::Vector3d::Zero();
  for (const auto& v : patch.normals)
    if (!std::isnan(v.x())) nsum += v.cast<double>();
  if (nsum.dot(out.normal) < 0) out.normal = -out.normal;
  double a0 = 1e9, a1 = -1e9, b0 = 1e9, b1 = -1e9;
  for (const auto& p : patch.xyz) {
    const Eigen::Vector3d d = p.cast<double>() - mean;
    a0 = std::min(a0, d.dot(out.major));
    a1 = std::max(a1, d.dot(out.major));
    b0 = std::min(b0, d.dot(mid));
    b1 = std::max(b1, d.dot(mid));
  }
  out.length = a1 - a0;
  out.breadth = b1 - b0;
  return out;
}

bool graspable(double extent_along_m, double extent_across_m, const GraspabilityConfig& cfg) {
  const double need = cfg.min_extent_factor * cfg.cup_diameter_m;
  return extent_along_m >= need && extent_across_m >= need;
}

Pose approachPose(const Eigen::Vector3d& centroid, const Eigen::Vector3d& approach_normal,
                  const Eigen::Vector3d& axis_hint) {
  const Eigen::Vector3d z = -approach_normal.normalized();
  Eigen::Vector3d x = axis_hint - axis_hint.dot(z) * z;
  if (x.norm() < 1e-6) x = z.unitOrthogonal();
  x.normalize();
  Pose T = Pose::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = z.cross(x);
  T.linear().col(2) = z;
  T.translation() = centroid;
  return T;
}

}  // namespace cell::perception
