#pragma once
// Patch-level geometry: PCA classification (curved vs planar), graspability, approach pose.
#include <vector>

#include "common/geometry.h"
#include "perception/cloud.h"
#include "perception/config.h"

namespace cell::perception {

struct PatchPca {
  Eigen::Vector3d mean{0, 0, 0};
  Eigen::Vector3d normal{0, 0, 1};   ///< smallest eigenvector, oriented like the point normals
  Eigen::Vector3d major{1, 0, 0};    ///< largest eigenvector
  double surface_variation = 0;      ///< lambda_min / (2 lambda_mid + lambda_min): length-blind
  double length = 0;                 ///< extent along major [m]
  double breadth = 0;                ///< extent along the middle eigenvector [m]
  double plane_rms = 0;              ///< RMS distance of the points to their PCA plane [m]
};

/// Points (and normals) of `indices` copied out of `cloud`.
Cloud extractPatch(const Cloud& cloud, const std::vector<int>& indices);
PatchPca patchPca(const Cloud& patch);
inline bool isPlanar(const PatchPca& pca, double planar_curvature_max) {
  return pca.surface_variation < planar_curvature_max;
}

/// A patch is graspable when its extent in the object frame (along and across) is at least
/// min_extent_factor * cup diameter in both directions.
bool graspable(double extent_along_m, double extent_across_m, const GraspabilityConfig& cfg);

/// Tool pose T_B_T for a suction grasp: origin at the centroid, z along -normal (into the
/// surface), x along `axis_hint` projected (the cylinder axis, or any direction).
Pose approachPose(const Eigen::Vector3d& centroid, const Eigen::Vector3d& approach_normal,
                  const Eigen::Vector3d& axis_hint);

}  // namespace cell::perception
