#pragma once
// Disturbance detection by image difference: two images from the same view pose -> mask of
// changed pixels (threshold, opening against noise, dilation) -> cloud points whose image
// projection falls in the mask are deleted -> patches that lost points are reported touched.
#include <vector>

#include "common/camera_model.h"
#include "common/geometry.h"
#include "perception/cloud.h"
#include "perception/config.h"
#include "perception/image.h"

namespace cell::perception {

/// Changed-pixel mask of two images of the same size. Empty mask for mismatched sizes.
Mask changedPixels(const ImageView& before, const ImageView& after, const DisturbanceConfig& cfg);

struct DisturbanceResult {
  std::vector<int> removed_points;  ///< indices into the cloud
  std::vector<int> touched_patches; ///< indices into `patches`
  std::size_t changed_pixels = 0;
};

/// Which cloud points and patches the changed area covers. `points_px` caches the projection.
DisturbanceResult applyDisturbance(const Cloud& cloud, const std::vector<std::vector<int>>& patches,
                                   const Mask& mask, const CameraModel& camera, const Pose& T_B_C,
                                   const DisturbanceConfig& cfg);

/// Patches with enough of their points flagged in `hit` (one flag per cloud point): the points'
/// equivalent pixel count reaches min_changed_px, or a fifth of the patch is flagged.
std::vector<int> touchedPatches(const std::vector<std::vector<int>>& patches, const std::vector<uint8_t>& hit,
                                const DisturbanceConfig& cfg);

/// Mark the image of a capsule (the segment a_B -> b_B with `radius_m` about it; a ball when the
/// two are one) in `mask`: the area a picked part covered, seen from the camera (the radius at
/// each point's depth).
void markCapsule(Mask& mask, const CameraModel& camera, const Pose& T_B_C, const Eigen::Vector3d& a_B,
                 const Eigen::Vector3d& b_B, double radius_m);

}  // namespace cell::perception
