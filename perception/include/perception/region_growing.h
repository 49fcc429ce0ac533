#pragma once
// Region growing, Algorithm 1 of the published method: points are visited as seeds in order
// of increasing curvature; a neighbour (within `radius_m`) joins the region when the angle
// between its normal and the current seed's is below the threshold, and becomes a further
// seed when its own curvature is below the curvature threshold. Regions outside
// [min_size, max_size] are discarded. With retry_curvature above the curvature threshold, the
// points of regions below min_size are grown once more with that seed threshold, each joining
// when its normal is within the angle of the region's mean normal (a rough face).
#include <vector>

#include "perception/cloud.h"
#include "perception/config.h"

namespace cell::perception {

/// Regions as lists of point indices, largest first. Needs cloud.normals and curvature.
std::vector<std::vector<int>> growRegions(const Cloud& cloud, const RegionConfig& cfg, double radius_m);

}  // namespace cell::perception
