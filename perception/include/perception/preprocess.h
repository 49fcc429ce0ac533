#pragma once
// Preprocessing of a scan: crop to the bin interior, voxel down-sampling, statistical outlier
// removal, normals with PCA curvature. Each stage is a pure function; all frames are B.
#include "common/config_types.h"
#include "perception/cloud.h"
#include "perception/config.h"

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

/// cropToBin (or validPoints when `bin` is null) then voxelDownsample in one pass, without the
/// intermediate cloud: the same voxels.
Cloud cropAndVoxelize(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& cfg, double voxel_m);

/// Drop points whose mean distance to their k nearest neighbours exceeds
/// mean + std_mul * sigma over the cloud (neighbours searched within 3 voxels).
Cloud removeStatisticalOutliers(const Cloud& in, const OutlierConfig& cfg, double search_radius_m);

/// Normals (unit, oriented towards `viewpoint`) and PCA surface variation
/// lambda_min / (lambda_0 + lambda_1 + lambda_2) from the neighbours within radius_m.
/// Points with fewer than 3 neighbours get a NaN normal and curvature 1.
void estimateNormals(Cloud& cloud, double radius_m, const Eigen::Vector3f& viewpoint);

}  // namespace cell::perception
