#pragma once
// One journal record per pick attempt sequence on a candidate, built in one place.
#include <cstdint>
#include <string>

#include "common/geometry.h"
#include "perception/pipeline.h"

namespace cell {

struct PickRecord {
  bool success = false;
  uint64_t pick = 0;  ///< the pick's number in the journal (successes only)
  const perception::Detection* det = nullptr;
  int attempts = 0;
  double tilt_deg = 0;
  Pose contact = Pose::Identity();   ///< the tool pose of the pick (T_B_T)
  double pick_s = 0;                 ///< from the start of the pick to the release
  Eigen::Vector3d success_offset_m = Eigen::Vector3d::Zero();  ///< the retry correction that held
  double uncertainty_level = 0.95;   ///< of the confidence ellipsoid written
  int64_t t_ns = 0;                  ///< cell clock
};

/// The record as one JSON line (no newline). Failed picks carry the detection, the attempts
/// and the uncertainty; successful ones also the pick pose, its timing and the held offset.
std::string journalLine(const PickRecord& r);

}  // namespace cell
