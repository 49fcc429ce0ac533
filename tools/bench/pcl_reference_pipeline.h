#pragma once
// The stock-PCL pipeline that bench-pipeline compares against (crop, VoxelGrid,
// StatisticalOutlierRemoval, NormalEstimation, RegionGrowing, SACSegmentationFromNormals).
#include <string>
#include <utility>
#include <vector>

#include "common/config_types.h"
#include "perception/cloud.h"
#include "perception/config.h"

namespace cell::bench {

struct ReferenceResult {
  int clusters = 0;
  int cylinders = 0;
  std::vector<std::pair<std::string, double>> stages_ms;
};

ReferenceResult runPclReference(const perception::OrganizedCloud& scan, const BinGeometry& bin,
                                const perception::PerceptionConfig& cfg);

}  // namespace cell::bench
