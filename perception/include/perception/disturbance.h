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

/// Mark a disc around the projection of `centre_B` (radius in metres) in `mask`: used to
/// mask the area of a picked object so occluded remnants below it are not attempted.
void markDisc(Mask& mask, const CameraModel& camera, const Pose& T_B_C, const Eigen::Vector3d& centre_B,
              double radius_m);

}  // namespace cell::perception
