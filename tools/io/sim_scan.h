#pragma once
// Offline scans of the simulated cell for tools and benchmarks: the planned sweep rendered
// profile by profile (pose samples every 4 ms, as the robot reports them) and assembled.
#include "controller/cell_config.h"
#include "drivers/sim/sim_cell.h"
#include "perception/cloud.h"

namespace cell::io {

struct SimScanResult {
  perception::OrganizedCloud cloud;
  std::vector<int> hits_per_object;  ///< scan points that came from each object
  int profiles = 0;
};

SimScanResult simulateScan(sim::SimCell& cell, const CellConfig& cfg, Rng& rng);

/// The view image from camera.view_pose.
void simulateImage(sim::SimCell& cell, const CellConfig& cfg, Rng& rng, Image& out);

}  // namespace cell::io
