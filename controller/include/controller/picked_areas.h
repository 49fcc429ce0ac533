#pragma once
// The disturbance check's judgement of one new image: what the image's changes mean for the
// scan's points and patches, once the parts picked since the last image are taken into account.
#include <cstdint>
#include <vector>

#include "common/camera_model.h"
#include "common/geometry.h"
#include "perception/cloud.h"
#include "perception/config.h"
#include "perception/image.h"
#include "perception/pipeline.h"

namespace cell {

struct PickedAreaJudgement {
  /// Changed pixels outside the picked parts' areas: something moved there or away.
  perception::Mask moved;
  /// Per cloud point: gone (where something moved, or with a picked part).
  std::vector<uint8_t> gone;
  /// Patches that lost enough points where something moved: they wait for a scan.
  std::vector<int> touched_patches;
  /// Patches that went with a picked part (pieces of it), not already in touched_patches.
  std::vector<int> with_part_patches;
  /// The undersides of the picked lying parts: what lay under them was never seen, and stays
  /// solid for the rod until a scan looks there.
  std::vector<Eigen::Vector3f> under_picked;
};

/// `changed`: the image difference at camera pose T_B_C; `picked`: the parts picked since the
/// image before (their solids, solidOf, with the ends the scan did not see); `alive`: the cloud
/// points still standing (one flag per point).
/// - Where a picked part covered the view (its solid seen from the camera, `margin_m` wider),
///   the image changed because it left: that tells nothing of what lay beside it, and is left
///   out of `moved`.
/// - What went with a part is judged in 3D: the points within `with_part_m` of its solid (its
///   own, and pieces of it found as other patches) are gone, and those patches with them; a
///   neighbour's points beside it stay.
/// - Elsewhere, the points seen in changed pixels are gone, and their patches touched; and so
///   in a picked part's area too where something changed just beside it (15 mm): what moved
///   there may have moved into the area.
PickedAreaJudgement judgePickedAreas(const perception::Mask& changed, const perception::Cloud& cloud,
                                     const std::vector<std::vector<int>>& patches, const std::vector<uint8_t>& alive,
                                     const std::vector<perception::Detection>& picked, const CameraModel& camera,
                                     const Pose& T_B_C, double floor_z, double margin_m, double with_part_m,
                                     const perception::DisturbanceConfig& cfg);

/// Did `d` lie on (or lean against) one of `picked`: its solid (solidOf) within `gap_m` of the
/// picked part's, with its middle higher? Taking that part away lets it drop, which an image
/// from above hardly shows.
bool restedOnPicked(const perception::Detection& d, const std::vector<perception::Detection>& picked, double floor_z,
                    double gap_m);

}  // namespace cell
