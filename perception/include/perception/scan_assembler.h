#pragma once
// ScanAssembler: stamped laser profiles (frame L) + stamped flange poses T_B_E -> an organized
// cloud in B. The flange pose at each profile's stamp is interpolated (linear position, slerp
// orientation) and the laser pose follows through the hand-eye calibration T_E_L.
#include <vector>

#include "common/geometry.h"
#include "perception/cloud.h"

namespace cell::perception {

/// One profile as the assembler needs it (decoupled from the driver's buffer type).
struct ProfileView {
  int64_t stamp_ns = 0;
  const float* x_m = nullptr;  ///< L x of each point [m] (NaN invalid)
  const float* z_m = nullptr;  ///< L z of each point [m]
  const uint16_t* intensity = nullptr;
  int points = 0;
};

struct AssembleStats {
  int profiles_in = 0;
  int profiles_without_pose = 0;  ///< stamp outside the pose samples: row left NaN
};

class ScanAssembler {
 public:
  /// `max_extrapolation_ns`: how far a stamp may lie outside the pose samples.
  ScanAssembler(const Pose& T_E_L, int64_t max_extrapolation_ns = 2'000'000)
      : T_E_L_(T_E_L), max_extrapolation_ns_(max_extrapolation_ns) {}

  AssembleStats assemble(const std::vector<ProfileView>& profiles,
                         const std::vector<StampedPose>& poses, OrganizedCloud& out) const;

 private:
  Pose T_E_L_;
  int64_t max_extrapolation_ns_;
};

/// A partial re-scan merged into the last full one: the rows of `base` (one per profile)
/// whose points lie, along `dir` (the sweep's direction, frame B), between `c0` and `c1` are
/// replaced by the rows of `fresh`, and every row is kept in order along `dir`. A row's place is
/// the mean of its valid points; rows without any are dropped. Returns how many rows of `base`
/// were replaced.
int replaceRows(OrganizedCloud& base, const OrganizedCloud& fresh, const Eigen::Vector3d& dir, double c0, double c1);

}  // namespace cell::perception
