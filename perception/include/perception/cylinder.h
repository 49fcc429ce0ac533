#pragma once
// Cylinder estimators behind one interface. Input: one patch (points and oriented normals,
// frame B, metres). Output: the axis, radius, visible length, inliers, the surface centroid
// (centre of the visible surface on the fitted cylinder) and the approach normal there.
#include <memory>
#include <optional>
#include <vector>

#include "perception/cloud.h"
#include "perception/config.h"

namespace cell::perception {

struct CylinderFit {
  Eigen::Vector3d axis_point{0, 0, 0};  ///< on the axis, at the middle of the visible extent
  Eigen::Vector3d axis{0, 0, 1};        ///< unit direction
  double radius = 0;                    ///< [m]
  double length = 0;                    ///< visible extent along the axis [m]
  std::vector<int> inliers;             ///< indices into the patch
  Eigen::Vector3d centroid{0, 0, 0};    ///< surface centroid [m]
  Eigen::Vector3d approach_normal{0, 0, 1};  ///< outward surface normal at the centroid
  int iterations = 0;
};

class CylinderEstimator {
 public:
  virtual ~CylinderEstimator() = default;
  virtual std::optional<CylinderFit> fit(const Cloud& patch) const = 0;
  virtual const char* name() const = 0;
};

/// msac | ransac | deterministic | pcl, by cfg.method.
std::unique_ptr<CylinderEstimator> makeEstimator(const EstimatorConfig& cfg);
std::unique_ptr<CylinderEstimator> makePclEstimator(const EstimatorConfig& cfg);

/// Fill length, axis_point, centroid and approach normal of a fit from its inliers
/// (shared by every estimator so that they are compared on the same definition).
void finishFit(const Cloud& patch, CylinderFit& fit);

/// Inliers of a model: |distance to axis - r| < inlier_m and normal within normal_deg of
/// the radial direction.
std::vector<int> cylinderInliers(const Cloud& patch, const Eigen::Vector3d& point,
                                 const Eigen::Vector3d& axis, double radius, double inlier_m,
                                 double normal_deg);

}  // namespace cell::perception
