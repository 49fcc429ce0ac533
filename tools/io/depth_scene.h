#pragma once
// A depth sensor of another kind than the cell's laser (a stereo or time-of-flight camera) seen
// through the simulated world: a pinhole grid of rays from a sensor at some distance and tilt
// above a table, range noise growing with the square of the distance, a little spatially
// correlated noise (stereo matching errors come in blobs), and the cloud written in the
// sensor's own frame (z forward), as such sensors write their files.
#include <vector>

#include "common/geometry.h"
#include "drivers/sim/world.h"
#include "perception/cloud.h"

namespace cell::io {

struct DepthSensorModel {
  int width = 640, height = 480;
  double fx = 580;                ///< pixels (fy equal)
  double distance_m = 0.7;        ///< from the sensor to the scene's centre on the table
  double tilt_deg = 30;           ///< view axis from the vertical
  double noise_m = 0.001;         ///< range noise at distance_m (1 sigma), grows with z^2
  double correlated_share = 0.3;  ///< part of that noise shared by 8 x 8 pixel blobs
  double dropout = 0.03;          ///< random missing pixels
};

struct DepthScene {
  perception::OrganizedCloud cloud;  ///< sensor frame S [m]
  Pose T_W_S = Pose::Identity();     ///< sensor in the world (table) frame
  std::vector<sim::SimObject> objects;  ///< in the world frame
};

/// Objects placed by the caller in the world frame (table top z = 0, scene centre at the origin).
DepthScene renderDepthScene(const DepthSensorModel& m, std::vector<sim::SimObject> objects, uint64_t seed);

}  // namespace cell::io
