#pragma once
// Preprocessing of a scan: crop to the bin interior, voxel down-sampling, statistical outlier
// removal, normals with PCA curvature. Each stage is a pure function; all frames are B.
#include "common/config_types.h"
#include "perception/cloud.h"
#include "perception/config.h"

#include <cstddef>

namespace cell::perception {

/// Keep the points inside the bin interior: walls (within wall_margin of an inner face),
/// the floor (below floor_margin) and everything outside are dropped. `kept_index`, when
/// given, receives the organized index of every kept point.
Cloud cropToBin(const OrganizedCloud& in, const BinGeometry& bin, const CropConfig& cfg,
                std::vector<int>* kept_index = nullptr);

/// Every valid point of an organized cloud, for clouds that are not bin scans.
Cloud validPoints(const OrganizedCloud& in, std::vector<int>* kept_index = nullptr);

/// One point per occupied voxel of edge `voxel_m`: the centroid of its points.
Cloud voxelDownsample(const Cloud& in, double voxel_m);

/// What the voxel pass saw of the cloud's own scale.
struct VoxelStats {
  bool want_residuals = false;  ///< in: also measure the off-plane spread (second moments per voxel)
  double voxel_m = 0;
  std::size_t points = 0;   ///< points accepted (inside the crop)
  std::size_t voxels = 0;   ///< occupied voxels
  double median_residual_m = 0;     ///< median off-plane spread in a voxel (0: not measured)
  std::size_t residual_voxels = 0;  ///< voxels the median is over (those with >= 8 points)
};

/// cropToBin (or validPoints when `bin` is null) then voxelDownsample in one pass, without the
/// intermediate cloud: the same voxels. With `stats`, the pass also counts points and voxels
/// (the point spacing) and, when asked, the median off-plane spread of the voxels' points.
Cloud cropAndVoxelize(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& cfg, double voxel_m,
                      VoxelStats* stats = nullptr);

/// The scales a cloud is processed at (PerceptionConfig::scale) and what was measured of it.
struct Scale {
  bool automatic = false;
  double spacing_m = 0;  ///< measured mean point spacing (0: not measured)
  double noise_m = 0;    ///< measured noise (0: not measured or not measurable)
  double voxel_m = 0, normal_radius_m = 0, region_radius_m = 0, inlier_m = 0;
  int region_min_size = 0;
};
/// Noise of an organized cloud (rows of neighbouring points, e.g. laser profiles or image rows)
/// from second differences along its rows and down its columns, the larger of the two (down
/// the columns a sweep's pose jitter between profiles shows too), inside the crop when `bin`
/// is given; 0 for an unorganized cloud or too few usable neighbours.
double organizedNoise(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& crop);
/// Spacing and noise from one voxel pass (noise 0 with fewer than 20 voxels of >= 8 points).
Scale measureScale(const VoxelStats& stats);
/// The voxel "auto" asks for, given what was measured: never below the configured one, never
/// above scale_rule.max_voxel_m.
double autoVoxel(const Scale& measured, const PerceptionConfig& cfg);
/// Every scale for a cloud voxelized at `voxel_m`: the configured ones with "fixed", grown with
/// the voxel and the measured noise (noise capped at what max_voxel_m allows) with "auto".
Scale scalesAt(const Scale& measured, double voxel_m, const PerceptionConfig& cfg);

/// Drop points whose mean distance to their k nearest neighbours exceeds
/// mean + std_mul * sigma over the cloud (neighbours searched within 3 voxels).
Cloud removeStatisticalOutliers(const Cloud& in, const OutlierConfig& cfg, double search_radius_m);

/// Normals (unit, oriented towards `viewpoint`) and PCA surface variation
/// lambda_min / (lambda_0 + lambda_1 + lambda_2) from the neighbours within radius_m.
/// Points with fewer than 3 neighbours get a NaN normal and curvature 1.
void estimateNormals(Cloud& cloud, double radius_m, const Eigen::Vector3f& viewpoint);

}  // namespace cell::perception
