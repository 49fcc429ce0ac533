#pragma once
// Top faces of standing objects from the camera image: the planar laser patch is projected
// into the image (T_C_B, intrinsics, distortion) to make a mask, the grey levels inside are
// equalised locally (CLAHE), Hough circles are searched with a radius prior from the patch
// size, and the circle centre is back-projected onto the patch plane -> the centroid.
#include <optional>

#include "common/camera_model.h"
#include "common/geometry.h"
#include "perception/cloud.h"
#include "perception/config.h"
#include "perception/image.h"
#include "perception/patch.h"

namespace cell::perception {

struct TopFace {
  Eigen::Vector3d centroid{0, 0, 0};  ///< circle centre on the plane, B [m]
  Eigen::Vector3d normal{0, 0, 1};    ///< plane normal (the approach normal)
  double radius_m = 0;
  Eigen::Vector2d centre_px{0, 0};
  double radius_px = 0;
};

/// Patch size of a top face: the smaller extent of a round patch, the length of a cut one
/// (longer than 1.6x its breadth).
double topFacePatchSize(const PatchPca& pca);
/// Radius prior [m] of a top face from its patch: slope * patch size + intercept.
double radiusPrior(const PatchPca& pca, const TopFaceConfig& cfg);

/// `rim_radius_m` > 0: the laser rim's circle, around which the image circle is searched.
std::optional<TopFace> detectTopFace(const Cloud& patch, const PatchPca& pca, const ImageView& image,
                                     const CameraModel& camera, const Pose& T_B_C,
                                     const TopFaceConfig& cfg, double rim_radius_m = 0);

}  // namespace cell::perception
